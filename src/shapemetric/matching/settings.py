"""The matcher's sizes and weights, a leaf (no imports): read by the embeddings, the joint
refinement and the command line's option defaults, without importing scipy to parse them."""

#: embedding dimension of the thesis (§4.4.5, 30 for both the spectral and the learned ones)
DEFAULT_DIMENSION = 30
#: weight of the salient affinity in A = (1 - theta) C + theta S (§4.2.3)
DEFAULT_THETA = 0.1
#: spectral embedding size for matching: the final size of ZoomOut (Melzi et al. 2019 refine
#: to 100-120 on FAUST)
ZOOMOUT_DIMENSION = 120
#: vertices above which a mesh is embedded through a reduced basis (``reduced_mesh_embedding``)
LARGE_MESH = 20_000
#: size of the reduced basis
REDUCED_SAMPLES = 5_000
#: weight ``w`` of the second pair of embeddings (chosen on FAUST pairs of training people,
#: ``benchmarks/learned_metric.py``)
DEFAULT_WEIGHT = 1.0
#: theta of A = (1 - theta) C + theta S for a learned metric's embeddings used beside the
#: spectral ones (``match --model``): the best of 0.001-0.1 on FAUST pairs of training people
#: (benchmarks/learned_metric.py)
LEARNED_THETA = 0.01
#: theta for a learned metric's embeddings matched alone: the best there too; the thesis' 0.1
#: was the worst
ALONE_THETA = 0.001
