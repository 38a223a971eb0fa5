"""warp_physdiff.assets"""
