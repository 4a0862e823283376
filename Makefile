# seakeep: two commands matter — `make serve` and `make test`. Both fetch libtorch on first use
# (scripts/libtorch.sh, cached under ~/.cache/seakeep) unless LIBTORCH points at your own.

CARGO      ?= cargo
WITH_TORCH := ./scripts/with-libtorch.sh
BIND       ?= 127.0.0.1:8080
DATA_DIR   ?= ./var

.PHONY: serve test build libtorch lint fmt clean

## serve: release build, then the server on $(BIND) with SQLite under $(DATA_DIR)
serve: build
	./target/release/seakeep serve --bind $(BIND) --data-dir $(DATA_DIR)

## test: every test (unit, integration over HTTP, physics and training checks; the S3 tests' moto server
## installed once by scripts/moto.sh), then the dashboard in a real headless Chromium (installed once by
## scripts/browser-setup.sh) and a short HTTP fuzz, both against the server binary the tests built
test:
	scripts/moto.sh --setup
	$(WITH_TORCH) $(CARGO) test --release --locked
	tests/browser/run.sh target/release/seakeep
	SEAKEEP_BIN=target/release/seakeep scripts/fuzz.sh --quick

## soak: the long reliability suites: crash (200 SIGKILLs), load (64 clients, 60 s), decoder properties
## (5000 cases), HTTP fuzz (100 examples per operation); prints their figures
.PHONY: soak
soak:
	scripts/soak.sh

## test-browser: the dashboard's browser tests against a release server (screenshots in target/browser-artifacts)
.PHONY: test-browser
test-browser: build
	tests/browser/run.sh target/release/seakeep

build:
	$(WITH_TORCH) $(CARGO) build --release --locked

## container: the Dockerfile's image built and run with podman (installed from Debian's packages if
## missing; base images made locally, no registry needed); /healthz must answer from the container
.PHONY: container
container:
	scripts/container.sh

libtorch:
	./scripts/libtorch.sh

lint:
	$(CARGO) fmt --check
	$(WITH_TORCH) $(CARGO) clippy --release --all-targets --locked -- -D warnings

fmt:
	$(CARGO) fmt

clean:
	$(CARGO) clean

## bench: the reduced paper study (all nine kinds and the linear baseline, cases 1, 2, 3 and 8, four responses, three trials, the
## PyTorch peer), under an hour on 2 cores; report and figures in bench/results/paper. The full-scale study
## is `seakeep bench paper --cases 1,2,3,4,5,6,7,8,9,10` (see the README).
## BENCH_THREADS=1 on a shared machine: libgomp's spinning threads slow down many times over when another
## process holds a core.
BENCH_THREADS ?= 2
BENCH_ARGS ?= --cases 1,2,3,8 --responses heave,pitch,tension,surge --models all --scale 0.05 --min-eval 10 \
	--trials 3 --max-train-cpu-s 4 --threads $(BENCH_THREADS) --peers
.PHONY: bench
bench: build
	bench/peers/setup.sh > /dev/null
	./target/release/seakeep bench paper $(BENCH_ARGS) --out bench/results/paper \
		--command-line "make bench (seakeep bench paper $(strip $(BENCH_ARGS)))"

## bench-accuracy: accuracy at a fixed training budget (src/cli/paper/accuracy.rs): cases 2 and 7 at scale 0.25,
## four responses, linear and six neural kinds, 10 minutes on 2 cores (1,200 CPU seconds) per training,
## 2 trials, multi-response networks and neuraloperator's FNO beside them; report in bench/results/accuracy.
## At the full budget this is about 19 hours on 2 cores: ACCURACY_ARGS sets a smaller one.
ACCURACY_ARGS ?= --cases 2,7 --scale 0.25 --budget-s 600 --clock cpu --trials 2 --threads 2 --multi --peers
.PHONY: bench-accuracy
bench-accuracy: build
	bench/peers/setup.sh > /dev/null
	./target/release/seakeep bench accuracy $(ACCURACY_ARGS) --out bench/results/accuracy \
		--command-line "make bench-accuracy (seakeep bench accuracy $(strip $(ACCURACY_ARGS)))"

## bench-fft: the simulator's own FFT (src/sea/fft.rs) against rustfft, one thread (bench/fft, its own package)
.PHONY: bench-fft
bench-fft:
	cargo run --release --quiet --manifest-path bench/fft/Cargo.toml

## bench-peers: seakeep vs PyTorch (FNO, GRU paper presets) side by side on this machine; makes bench/peers/.venv once (~2.6 GB download)
.PHONY: bench-peers
bench-peers:
	bench/peers/run.sh
