"""Non-rigid shape matching (thesis ch. 4): embeddings, correspondences, refinement.

``match_meshes`` is the one call for two meshes as a user has them (any size, several pieces,
any scale, optionally a learned metric beside the spectral embeddings):

    from shapemetric.matching import match_meshes
    found = match_meshes(source_vertices, source_faces, target_vertices, target_faces)
    found.map                  # (n_target,) the source vertex of every target vertex
    found.trust.score          # in [0, 1]: below 0.5 the map has probably failed

Point descriptors are the wave kernel signature beside those of a small learned network
(``DescriptorNet``, bundled; ``descriptors="wks"`` leaves it out).

Names are imported on first use.
"""

from shapemetric._lazy import lazy_names

#: public name -> submodule that defines it
_NAMES = {
    "DescriptorNet": "descriptor_net",
    "Embedding": "embedding",
    "MeshMatch": "meshes",
    "match_meshes": "meshes",
    "mesh_map_trust": "meshes",
    "Trust": "trust",
    "mesh_embedding": "embedding",
    "load_descriptor_net": "descriptor_net",
}

__getattr__, __dir__ = lazy_names(__name__, _NAMES)
__all__ = sorted(_NAMES)
