"""warp_physdiff.metrics"""
