"""Non-rigid shape matching (thesis ch. 4): embeddings, correspondences, refinement."""
