"""warp_physdiff.export"""
