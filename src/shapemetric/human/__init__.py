"""Human shape and pose priors (thesis ch. 6): body and pose data, auto-encoders, latent GANs.

Data handling (BVH, skeletons, body sets) needs only numpy/scipy; the models need the
optional ``torch`` extra. Names are imported on first use.

    from shapemetric.human import load_prior
    prior = load_prior()                      # the bundled priors
    bodies = prior.sample_bodies(10, seed=0)  # (10, 13718, 3) vertices, metres
"""

from shapemetric._lazy import lazy_names

#: public name -> submodule that defines it
_NAMES = {
    "BodySet": "bodies",
    "HumanPrior": "prior",
    "Motion": "bvh",
    "Skeleton": "bvh",
    "animate": "motion",
    "load_bodies": "bodies",
    "load_prior": "prior",
    "read_body": "export",
    "read_bvh": "bvh",
    "retarget_clip": "export",
    "read_prior": "prior",
    "sample_bodies": "bodies",
    "write_bvh": "bvh",
    "write_motion": "export",
    "write_samples": "export",
}

__getattr__, __dir__ = lazy_names(__name__, _NAMES)
__all__ = sorted(_NAMES)
