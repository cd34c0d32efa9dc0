"""The learned unified metric of thesis chapter 4: saliency and matching from one metric.

* ``features``: the raw multi-scale SH inputs (numpy);
* ``model``: the RNN / MLP embeddings, the pooled and soft-thresholded metric, eq. 4.7's
  saliency and eq. 4.6's losses (torch);
* ``data``: training pools from the gaze and FAUST sets, and the fixed splits;
* ``training``: the trainer, checkpoints and resume;
* ``store``: model folders, and saliency at inference;
* ``embedding``: the saliency-induced embeddings for matching (eq. 4.2).

The public names below are imported on first use:

    from shapemetric.learned import load_model
    learned = load_model()                 # the bundled model; or load_model("my-model/")

Everything that imports torch does so lazily or lives in ``model``/``training``, so that
``features`` and ``data`` work without the ``torch`` extra.
"""

from shapemetric._lazy import lazy_names

#: public name -> submodule that defines it
_NAMES = {
    "LearnedEmbedder": "embedding",
    "LearnedMetric": "store",
    "Recipe": "recipe",
    "learned_embedding": "embedding",
    "load_model": "store",
    "read_model": "store",
    "train_model": "training",
}

__getattr__, __dir__ = lazy_names(__name__, _NAMES)
__all__ = sorted(_NAMES)
