# The whole set-up is `make demo` and `make test`; both build .venv from nothing.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO   ?= demo-output

.PHONY: demo test viewer docs models bench latency batch-bench app-bench face-quality face-detection video-jitter report human-report human-posture learned-report learned-pictures learned-cv learned-smoothness learned-bench learned-bounded learned-matching matching-peers matching-report viewpoint-report simplify-report pages browser \
	fixtures clean

# the environment takes about 3.5 GB (torch 754 MB, VTK 566 MB, warp 401 MB for anny); pip's
# cache is off so that the install needs no second copy of the wheels
$(STAMP): pyproject.toml src/shapemetric/mesh/_field.c
	@free=$$(df -Pk . | awk 'NR==2 {print $$4}'); [ "$$free" -ge 3500000 ] || \
		echo "warning: $$((free / 1024)) MB free here; the environment needs about 3.5 GB"
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-cache-dir \
		-e '.[render,face,web,dev,docs,human,cluster,tables]'
	touch $(STAMP)

# the 3D viewer's WebGL library: three.js (MIT) from npm, at the version package-lock.json
# pins, copied into the package with its licence (shapemetric view inlines it in each page)
VIEWER := src/shapemetric/viz/assets/three.module.min.js
$(VIEWER): tools/viewer/package.json tools/viewer/package-lock.json
	npm ci --prefix tools/viewer --silent --no-audit --no-fund
	mkdir -p src/shapemetric/viz/assets
	cp tools/viewer/node_modules/three/build/three.module.min.js \
		tools/viewer/node_modules/three/examples/jsm/controls/OrbitControls.js \
		src/shapemetric/viz/assets/
	cp tools/viewer/node_modules/three/LICENSE src/shapemetric/viz/assets/THREE-LICENSE.txt

viewer: $(VIEWER)

# the Khronos glTF validator (npm's gltf-validator, at the version package-lock.json pins): the
# tests run it on every kind of .glb the human job writes; not needed at run time
VALIDATOR := tools/gltf/node_modules/gltf-validator/package.json
$(VALIDATOR): tools/gltf/package.json tools/gltf/package-lock.json
	npm ci --prefix tools/gltf --silent --no-audit --no-fund
	touch $(VALIDATOR)

# every job on bundled, freely licensed inputs with the bundled models -> demo-output/index.html
demo: $(STAMP) $(VIEWER)
	mkdir -p $(DEMO)
	$(VENV)/bin/shapemetric saliency src/shapemetric/data/bunny.ply \
		-o $(DEMO)/bunny_saliency.ply --values $(DEMO)/bunny_saliency.npy \
		--render $(DEMO)/bunny_saliency.png
	$(VENV)/bin/shapemetric saliency src/shapemetric/data/bunny.ply --method learned \
		--render $(DEMO)/bunny_learned_saliency.png --quiet
	$(VENV)/bin/shapemetric beautify src/shapemetric/data/astronaut.jpg \
		-o $(DEMO)/astronaut_beautified.jpg
	$(VENV)/bin/shapemetric human sample --n 12 -o $(DEMO)/human --force \
		--render $(DEMO)/human_samples.png --quiet
	$(VENV)/bin/shapemetric human sample --n 2 --posed --seed 3 -o $(DEMO)/posed --force \
		--render $(DEMO)/human_posed.png --view both --quiet
	$(VENV)/bin/shapemetric match $(DEMO)/posed/posed/body_00000.ply \
		$(DEMO)/posed/posed/body_00001.ply -o $(DEMO)/posed_match.txt \
		--render $(DEMO)/posed_match.png --quiet
	$(VENV)/bin/shapemetric view $(DEMO)/bunny_saliency.ply --html $(DEMO)/bunny_saliency_view.html --quiet
	$(VENV)/bin/shapemetric viewpoint src/shapemetric/data/bunny.ply -o $(DEMO)/bunny_view.png --quiet
	$(VENV)/bin/shapemetric simplify src/shapemetric/data/bunny.ply -o $(DEMO)/bunny_simplified.ply \
		--faces 0.2 --quiet
	$(VENV)/bin/shapemetric view $(DEMO)/bunny_simplified.ply --html $(DEMO)/bunny_simplified_view.html --quiet
	$(VENV)/bin/shapemetric view $(DEMO)/posed/posed/body_00000.ply $(DEMO)/posed/posed/body_00001.ply \
		--map $(DEMO)/posed_match.txt --html $(DEMO)/posed_match_view.html --quiet
	$(PY) -m shapemetric.viz.demo_page $(DEMO)

# headless Chromium for the web app's end-to-end tests: Debian's package, installed when
# running as root (CI); elsewhere the browser tests skip and say why
browser:
	@command -v chromium >/dev/null || { [ "$$(id -u)" = 0 ] && apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null && apt-get clean; } || \
		echo "chromium is not installed: the browser tests will skip"

# BVH fixtures for the pose reader's tests: Debian's assimp-testmodels (CMU clips), installed
# when running as root (CI); elsewhere those tests skip and say why
fixtures:
	@[ -d /usr/share/assimp/models/BVH ] || { [ "$$(id -u)" = 0 ] && apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -qq assimp-testmodels >/dev/null && apt-get clean; } || \
		echo "assimp-testmodels is not installed: the BVH fixture tests will skip"

test: $(STAMP) $(VIEWER) $(VALIDATOR) browser fixtures
	$(PY) -m ruff check src tests benchmarks tools
	$(PY) -m pytest
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --quiet --site-dir $$(mktemp -d)

# the documentation site (user guides, CLI and API reference, decisions, results) -> site/
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir site

# Result pages: each target below writes its pages, their JSON and pictures to docs/results/
# (declared in benchmarks/_bench/pages.py, checked by tests/test_results_pages.py) and everything
# else (raw outputs, models) to benchmarks/out/, which git ignores
bench: $(STAMP)
	$(PY) benchmarks/saliency_timing.py
	$(PY) benchmarks/face_timing.py

# each quick-start command on its bundled input, whole process, median of 5, beside the cost
# of merely reading the same input (about 2 minutes)
latency: $(STAMP)
	$(PY) benchmarks/latency.py

# meshes a minute over the shared CGAL meshes: 1 and 2 local workers, a local Dask cluster
batch-bench: $(STAMP)
	$(PY) benchmarks/batch_throughput.py

# damage measures of beautified photos (folds, bending, roughness, identity) and contact sheets
face-quality: $(STAMP)
	$(PY) benchmarks/face_quality.py

# is the face found? the shared Helen photos as shot, turned by up to 45 degrees and shrunk to
# an eighth: the share found (landmarks within the field's failure bound) and the seconds
face-detection: $(STAMP)
	$(PY) benchmarks/face_detection.py

# does a beautified video stay steady? synthetic clips of a still through a moving camera that
# takes the face out of the frame and back (the truth known): the landmarks' jitter against the
# edit's, and a face that comes back (a few minutes)
video-jitter: $(STAMP)
	$(PY) benchmarks/video_jitter.py

# the browser app under load: 1, 10 and 50 simulated users against a real `shapemetric serve`
app-bench: $(STAMP)
	$(PY) benchmarks/app_load.py

report: $(STAMP)
	$(PY) benchmarks/saliency_vr_gaze.py

# the view that shows the most saliency (Lee et al. 2005 §6) against 100 random views on the
# meshed gaze shapes: the share of the people's fixation it sees, and a view by area alone
viewpoint-report: $(STAMP)
	$(PY) benchmarks/viewpoint.py

# the meshed gaze shapes simplified to 10 % of their faces, plainly and weighted by each
# saliency map (Lee et al. 2005 §5): distance of the people's fixations to the surface, and
# the two-sided mean and Hausdorff distances (about 50 minutes on two busy cores)
simplify-report: $(STAMP)
	$(PY) benchmarks/simplify.py

# trains both human priors (ours and the geometry-space baseline) and writes their report
human-report: $(STAMP)
	$(PY) benchmarks/human_priors.py --baseline-steps 5000

# head tilt of the posed bodies `human sample --posed` writes, and of real mocap retargeted
# the same way (a few minutes)
human-posture: $(STAMP)
	$(PY) benchmarks/human_posture.py

# trains the chapter-4 learned metric, then writes its validation, matching and ablation report,
# and the per-point gradient-boosting baseline on the same inputs (scikit-learn: the bench extra)
learned-report: $(STAMP)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-cache-dir -e '.[bench]'
	$(PY) benchmarks/learned_metric.py
	$(PY) benchmarks/per_point_baseline.py

# the README's pictures of the learned metric (docs/images/bunny_learned_*.png), drawn on the
# bundled bunny with the model `make learned-report` trained (`--model DIR`: another one)
learned-pictures: $(STAMP)
	$(PY) benchmarks/learned_pictures.py

# 5-fold cross-validation by shape of learned saliency over the 42 gaze shapes, beside chapter 3,
# the baselines and the per-point learner on the same folds (one thread; about 75 minutes)
learned-cv: $(STAMP)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-cache-dir -e '.[bench]'
	$(PY) benchmarks/learned_cv.py

# roughness of the learned map, chapter 3's and a random one against the people's fixation
# maps, on every VR gaze shape (about 11 minutes)
learned-smoothness: $(STAMP)
	$(PY) benchmarks/learned_smoothness.py

# the chapter-4 benchmarks that need no trained model: the learned metric's inference time
# (random weights of the recommended architecture) and the spectral matching baseline on FAUST
learned-bench: $(STAMP)
	$(PY) benchmarks/learned_timing.py
	$(PY) benchmarks/matching_faust.py

# learned saliency (spread draws) beside chapter 3 on the armadillo and the dragon, same run;
# then the memory estimates behind --memory-limit against measured peaks
learned-bounded: $(STAMP)
	$(PY) benchmarks/learned_bounded.py
	$(PY) benchmarks/learned_memory.py

# the field's protocol: every ordered pair of FAUST_r's test shapes 80-99 (380), ours and pyFM
# on the same pairs, the published figures beside them, and the trust score's AUROC (about an
# hour on two cores; scored pairs are kept in benchmarks/out/ and a rerun continues)
matching-report: $(STAMP)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-cache-dir -e '.[bench]'
	$(PY) benchmarks/matching_report.py

# our matcher against pyFM (pyfmaps, in the bench extra) on 12 pairs of held-out FAUST people,
# then on 12 pairs of re-meshed anny bodies of different builds (whole, and a hand cut off),
# then on 16 pairs of warped CGAL animals and figures, then with the source subdivided to about
# 80,000 vertices
matching-peers: $(STAMP)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-cache-dir -e '.[bench]'
	$(PY) benchmarks/matching_peers.py
	OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 $(PY) benchmarks/matching_bodies.py
	OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 $(PY) benchmarks/matching_warps.py
	$(PY) benchmarks/matching_large.py

# the bundled learned metric fine-tuned with the matching term, against the untrained control
# on 12 pairs of held-out FAUST people, and its saliency (one thread; about 1.5 hours)
learned-matching: $(STAMP)
	OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 $(PY) benchmarks/learned_matching.py

# re-creates every bundled model (src/shapemetric/models/) from ../shared/data with the commands
# in their cards, and rewrites the cards (scores, sizes, SHA-256); `python
# tools/models/build_models.py --cards-only` rewrites the cards alone (nothing trained or scored)
models: $(STAMP)
	$(PY) tools/models/build_models.py

# re-render every result page from its JSON (each page's script with --page-only; nothing is rerun)
pages: $(STAMP)
	$(PY) benchmarks/pages.py render

clean:
	rm -rf $(VENV) $(DEMO) site .pytest_cache benchmarks/out
