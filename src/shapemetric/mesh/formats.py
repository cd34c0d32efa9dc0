"""The file types a shape is read from (a leaf: no imports), shared by the command line's
folder runs and the app's upload check so that the list lives once."""

#: suffixes `load_shape` reads: meshes through trimesh, and (V, 3) point clouds as .npy
SHAPE_SUFFIXES = (".ply", ".off", ".obj", ".stl", ".glb", ".gltf", ".npy")
