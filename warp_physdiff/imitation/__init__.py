"""warp_physdiff.imitation"""
