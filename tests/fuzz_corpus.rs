//! Replays the fuzz corpus and every input that once crashed a reader (`fuzz/corpus/TARGET/`,
//! `fuzz/regressions/TARGET/`) through the same harness the AFL++ targets use, so an ordinary
//! `cargo test` keeps checking what fuzzing found.

#[path = "../fuzz/harness.rs"]
mod harness;

use std::path::Path;

fn replay(target: &str, run: fn(&[u8])) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let mut inputs = 0;
    for kind in ["corpus", "regressions"] {
        let Ok(dir) = std::fs::read_dir(root.join(kind).join(target)) else {
            continue;
        };
        for entry in dir {
            let path = entry.unwrap().path();
            let data = std::fs::read(&path).unwrap();
            let outcome = std::panic::catch_unwind(|| run(&data));
            assert!(outcome.is_ok(), "{} made the reader panic", path.display());
            inputs += 1;
        }
    }
    assert!(
        inputs >= 5,
        "fuzz/corpus/{target} holds only {inputs} inputs"
    );
}

#[test]
fn the_q_table_reader_survives_its_corpus() {
    replay("q_table", harness::q_table);
}

#[test]
fn the_checkpoint_metadata_reader_survives_its_corpus() {
    replay("checkpoint_json", harness::checkpoint_json);
}

#[test]
fn the_safetensors_reader_survives_its_corpus() {
    replay("safetensors", harness::safetensors);
}

#[test]
fn the_config_reader_survives_its_corpus() {
    replay("config", harness::config);
}

#[test]
fn the_sweep_reader_survives_its_corpus() {
    replay("sweep", harness::sweep);
}

#[test]
fn the_web_apps_socket_reader_survives_its_corpus() {
    replay("socket_message", harness::socket_message);
}

#[test]
fn the_web_apps_run_request_reader_survives_its_corpus() {
    replay("run_request", harness::run_request);
}

#[test]
fn the_web_apps_host_and_origin_check_survives_its_corpus() {
    replay("request_host", harness::request_host);
}
