site_name: shapemetric
site_description: >-
  Metric representations for shape analysis: mesh saliency, learned saliency and matching,
  face beautification, human shape and pose priors (S. Hu, 2020).
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.highlight

# docs/ holds the hooks' sources beside the pages: they are not part of the site
exclude_docs: |
  hooks/
  *.py
  *.pyc
  __pycache__/

hooks:
  - docs/hooks/cli_reference.py

# broken links and anchors fail --strict; pages left out of the nav, absolute links and links
# that are neither pages nor files are only reported
validation:
  nav:
    omitted_files: info
    not_found: warn
    absolute_links: info
  links:
    not_found: warn
    anchors: warn
    absolute_links: info
    unrecognized_links: info

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            # the numpydoc parser's two warnings fail --strict on prose after a Parameters
            # section; the docs build must not depend on every docstring's layout
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_if_no_docstring: false
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false

nav:
  - Home: index.md
  - Install: guide/install.md
  - Guides:
      - Saliency (ch. 3): guide/saliency.md
      - Learned metric and matching (ch. 4): guide/learned.md
      - Faces (ch. 5): guide/faces.md
      - Human priors (ch. 6): guide/human.md
      - Whole data sets (batch and Dask): guide/batch.md
  - Architecture: architecture.md
  - Reference:
      - Command line: reference/cli.md
      - API:
          - Index: reference/api/index.md
          - saliency: reference/api/saliency.md
          - mesh: reference/api/mesh.md
          - metric: reference/api/metric.md
          - measures: reference/api/measures.md
          - evaluate: reference/api/evaluate.md
          - datasets: reference/api/datasets.md
          - learned: reference/api/learned.md
          - matching: reference/api/matching.md
          - face: reference/api/face.md
          - human: reference/api/human.md
          - models: reference/api/models.md
          - viz: reference/api/viz.md
          - web: reference/api/web.md
  - Research notes:
      - Decisions:
          - decisions/index.md
          - Saliency and evaluation (ch. 3):
              - decisions/normalisation.md
              - decisions/distance-field.md
              - decisions/sphere-sampling.md
              - decisions/field-grid.md
              - decisions/truncated-power-method.md
              - decisions/blas-threads.md
              - decisions/saliency-output.md
              - decisions/saliency-baselines.md
              - decisions/auc-over-blur.md
              - decisions/blur-pooling.md
              - decisions/vr-gaze-meshes.md
              - decisions/robustness-corruptions.md
              - decisions/salient-simplification.md
              - decisions/viewpoint.md
          - Learned metric and matching (ch. 4):
              - decisions/learned-inputs.md
              - decisions/visibility-openness.md
              - decisions/training-target.md
              - decisions/metric-scale.md
              - decisions/metric-consistency.md
              - decisions/splits.md
              - decisions/cross-validation.md
              - decisions/network-width.md
              - decisions/training-points.md
              - decisions/model-averaging.md
              - decisions/training-reproducibility.md
              - decisions/reproducible-training.md
              - decisions/inference-sweeps.md
              - decisions/draw-points.md
              - decisions/scale-as-training.md
              - decisions/interpolation-width.md
              - decisions/spread-draws.md
              - decisions/learned-roughness.md
              - decisions/up-axis.md
              - decisions/affinity-balance.md
              - decisions/joint-embeddings.md
              - decisions/untrained-control.md
              - decisions/mirror-images.md
              - decisions/zoomout-matching.md
              - decisions/oriented-maps.md
              - decisions/learned-descriptors.md
              - decisions/descriptor-refinement.md
              - decisions/swapped-parts.md
              - decisions/trust.md
              - decisions/second-matching-set.md
              - decisions/matching-loss.md
          - Faces (ch. 5):
              - decisions/face-metric.md
              - decisions/face-prior-vectors.md
              - decisions/meanshift-bandwidth.md
              - decisions/target-metric.md
              - decisions/face-reshaping.md
              - decisions/face-warp.md
              - decisions/face-resampling.md
              - decisions/face-safety.md
              - decisions/face-detection.md
              - decisions/photo-io.md
          - Human priors (ch. 6):
              - decisions/human-bodies.md
              - decisions/human-poses.md
              - decisions/linear-chart.md
              - decisions/baseline-discriminators.md
              - decisions/human-training.md
              - decisions/pose-representation.md
              - decisions/human-measures.md
              - decisions/human-retargeting.md
              - decisions/human-motion.md
      - Results:
          - Latency on small inputs: results/latency.md
          - Saliency timing: results/saliency-timing.md
          - Face timing: results/face-timing.md
          - Does a face look right?: results/face-quality.md
          - Is the face found?: results/face-detection.md
          - Does a video stay steady?: results/video-jitter.md
          - App under load: results/app-load.md
          - Batch throughput: results/batch-throughput.md
          - Saliency on VR gaze: results/saliency-vr-gaze.md
          - Simplification against gaze: results/simplify.md
          - Best views against gaze: results/viewpoint.md
          - Human priors: results/human-priors.md
          - Human posture: results/human-posture.md
          - Learned saliency, cross-validated: results/learned-cv.md
          - Learned saliency, roughness: results/learned-smoothness.md
          - Learned metric: results/learned-metric.md
          - Per-point baseline: results/per-point-baseline.md
          - Learned timing: results/learned-timing.md
          - Bounded learned inference: results/learned-bounded.md
          - Memory of learned work: results/learned-memory.md
          - Matching on FAUST_r's test protocol: results/matching-protocol.md
          - Matching on FAUST: results/matching-faust.md
          - Matching against pyFM: results/matching-peers.md
          - Matching anny bodies against pyFM: results/matching-bodies.md
          - Matching warped shapes against pyFM: results/matching-warps.md
          - Matching a large mesh: results/matching-large.md
          - A metric trained to match: results/learned-matching.md
