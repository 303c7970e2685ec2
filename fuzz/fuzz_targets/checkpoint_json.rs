//! `scripts/fuzz.sh checkpoint_json MINUTES`: AFL++ through afl.rs; see fuzz/harness.rs.

#[path = "../harness.rs"]
mod harness;

fn main() {
    afl::fuzz!(|data: &[u8]| harness::checkpoint_json(data));
}
