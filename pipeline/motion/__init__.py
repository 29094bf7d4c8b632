"""Ground floor: skeletons, BVH, rotations, kinematics, mirroring and pose features (imports nothing above it)."""
