#!/usr/bin/env bash
# Fuzzes one of the readers in fuzz/fuzz_targets/ with AFL++ (through afl.rs, on the stable
# toolchain) for MINUTES minutes, starting from its committed corpus, then:
#   - prints what the run did (executions, coverage, paths, crashes) from AFL++'s fuzzer_stats;
#   - copies every crashing input into fuzz/regressions/TARGET/ (replayed by tests/fuzz_corpus.rs)
#     and exits 1 if there was one;
#   - replaces fuzz/corpus/TARGET/ with the minimised corpus (afl-cmin.bash over the committed
#     inputs and the new queue), each file named by the SHA-1 of its contents.
# Not part of CI: run it by hand (each target 10 minutes or more), then commit the corpus.
#
#   scripts/fuzz.sh TARGET MINUTES        # e.g. scripts/fuzz.sh run_request 10
#   scripts/fuzz.sh --list                # the targets
#
# Installs cargo-afl (crates.io) and builds its AFL++ when missing. Work files go under
# fuzz/afl/ (ignored by git).
set -euo pipefail
cd "$(dirname "$0")/../fuzz"

targets=$(sed -n 's/^name = "\(.*\)"$/\1/p' Cargo.toml | grep -v '^cartpole-rl-fuzz$')
if [ "${1:-}" = "--list" ]; then
    echo "$targets"
    exit 0
fi
if [ $# -ne 2 ] || ! grep -qx "$1" <<<"$targets" || ! [[ "$2" =~ ^[0-9]+$ ]] || [ "$2" -lt 1 ]; then
    echo "usage: scripts/fuzz.sh TARGET MINUTES (MINUTES a whole number of at least 1); the targets:" >&2
    echo "$targets" | sed 's/^/  /' >&2
    exit 2
fi
target=$1
minutes=$2

if ! cargo afl --version >/dev/null 2>&1; then
    cargo install --locked cargo-afl
fi
# Builds AFL++ and its LLVM runtime for this toolchain once; says so and does nothing after.
cargo afl config --build >/dev/null 2>&1 || true

cargo afl build --release --bin "$target"
binary="target/release/$target"

work="afl/$target"
rm -rf "$work"
mkdir -p "$work"
export AFL_NO_UI=1 AFL_SKIP_CPUFREQ=1 AFL_I_DONT_CARE_ABOUT_MISSING_CRASHES=1 AFL_NO_AFFINITY=1
# A reader's input is at most a few hundred KiB (a safetensors file of the largest network).
cargo afl fuzz -V $((minutes * 60)) -t 2000 -i "corpus/$target" -o "$work/out" -- "$binary" \
    > "$work/fuzz.log" 2>&1 || { tail -30 "$work/fuzz.log" >&2; exit 1; }

stats="$work/out/default/fuzzer_stats"
value() { sed -n "s/^$1 *: *//p" "$stats"; }
crashes=$(find "$work/out/default/crashes" -type f -name 'id:*' | wc -l)
hangs=$(find "$work/out/default/hangs" -type f -name 'id:*' | wc -l)
echo "target $target: $(value run_time) s fuzzed, $(value execs_done) executions ($(value execs_per_sec)/s), corpus $(value corpus_count) inputs, edges $(value edges_found) of $(value total_edges) ($(value bitmap_cvg)), $crashes crashes, $hangs hangs"

if [ "$crashes" -gt 0 ]; then
    mkdir -p "regressions/$target"
    for f in "$work/out/default/crashes"/id:*; do
        cp "$f" "regressions/$target/$(sha1sum "$f" | cut -c1-40)"
    done
    echo "the crashing inputs are in fuzz/regressions/$target/: fix the reader, then run again" >&2
    exit 1
fi

# The minimised corpus: the committed inputs and the new queue, down to the ones that add edges
# (afl-cmin.bash: the Python afl-cmin of this AFL++ finds no edges in afl.rs's targets).
cmin=$(ls "$HOME"/.local/share/afl.rs/rustc-"$(rustc -V | cut -d' ' -f2)"-*/afl.rs-*/afl/bin/afl-cmin.bash | tail -1)
afl_bin=$(dirname "$cmin")
mkdir -p "$work/all"
cp "corpus/$target"/* "$work/all/"
for f in "$work/out/default/queue"/id:*; do
    cp "$f" "$work/all/$(sha1sum "$f" | cut -c1-40)"
done
PATH="$afl_bin:$PATH" "$cmin" -t 2000 -i "$work/all" -o "$work/min" -- "$binary" > "$work/cmin.log" 2>&1
kept=$(find "$work/min" -type f | wc -l)
if [ "$kept" -eq 0 ]; then
    echo "afl-cmin kept nothing (see fuzz/$work/cmin.log); the corpus is left as it was" >&2
    exit 1
fi
rm -rf "corpus/$target"
mkdir -p "corpus/$target"
for f in "$work/min"/*; do
    cp "$f" "corpus/$target/$(sha1sum "$f" | cut -c1-40)"
done
echo "target $target: corpus minimised to $kept inputs in fuzz/corpus/$target/ (from $(find "$work/all" -type f | wc -l))"
