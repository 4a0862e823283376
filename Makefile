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

## test: every test (unit, integration over HTTP, physics and training checks)
test:
	$(WITH_TORCH) $(CARGO) test --release --locked

build:
	$(WITH_TORCH) $(CARGO) build --release --locked

libtorch:
	./scripts/libtorch.sh

lint:
	$(CARGO) fmt --check
	$(WITH_TORCH) $(CARGO) clippy --release --all-targets --locked -- -D warnings

fmt:
	$(CARGO) fmt

clean:
	$(CARGO) clean

## bench-peers: seakeep vs PyTorch (FNO, GRU paper presets) side by side on this machine; makes bench/peers/.venv once (~2.6 GB download)
.PHONY: bench-peers
bench-peers:
	bench/peers/run.sh
