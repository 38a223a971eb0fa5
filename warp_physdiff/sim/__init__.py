"""warp_physdiff.sim"""
