//! Every plot is an SVG or a PNG by its extension, with its text set in the embedded font; the
//! GIF carries its labels as text.

use std::path::Path;

use assert_cmd::Command;
use predicates::prelude::*;

fn cartpole() -> Command {
    let mut cmd = Command::cargo_bin("cartpole").unwrap();
    cmd.current_dir(env!("CARGO_MANIFEST_DIR"));
    cmd
}

/// A PNG's size and its RGB pixels.
fn read_png(path: &Path) -> ((u32, u32), Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    (
        (info.width, info.height),
        buf[..info.buffer_size()].to_vec(),
    )
}

/// Dark pixels in rows `rows` of an RGB image `width` wide: text where nothing else is drawn.
fn dark_pixels(rgb: &[u8], width: u32, channels: usize, rows: std::ops::Range<u32>) -> usize {
    let stride = width as usize * channels;
    rgb[rows.start as usize * stride..rows.end as usize * stride]
        .chunks_exact(channels)
        .filter(|p| p[..3].iter().all(|&c| c < 100))
        .count()
}

#[test]
fn a_policy_map_is_a_png_with_its_title_or_an_svg_by_the_extension() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("map.png");
    cartpole()
        .args([
            "plot-policy",
            "--cells",
            "20",
            "--model",
            "models/dqn-cartpole-v1",
            "--out",
        ])
        .arg(&png)
        .assert()
        .success();
    let ((w, h), rgb) = read_png(&png);
    assert_eq!((w, h), (640, 540));
    // The title sits in the top rows, above the chart: its glyphs are dark pixels there.
    assert!(dark_pixels(&rgb, w, 3, 0..30) > 200, "no title text drawn");
    let svg = dir.path().join("Map.SVG");
    cartpole()
        .args([
            "plot-policy",
            "--cells",
            "20",
            "--model",
            "models/dqn-cartpole-v1",
            "--out",
        ])
        .arg(&svg)
        .assert()
        .success();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.contains("DQN greedy policy on cartpole"));
    cartpole()
        .args(["plot-policy", "--model", "models/dqn-cartpole-v1", "--out"])
        .arg(dir.path().join("map.jpg"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("plots are .svg or .png files"));
}

#[test]
fn robustness_curves_are_written_as_png_too() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("curves.png");
    cartpole()
        .args([
            "robustness",
            "--model",
            "models/q-table.json",
            "--vary",
            "push-force",
            "--levels",
            "0,10",
            "--episodes",
            "5",
            "--plot",
        ])
        .arg(&png)
        .assert()
        .success();
    let ((w, _), rgb) = read_png(&png);
    assert!(dark_pixels(&rgb, w, 3, 0..30) > 200, "no title text drawn");
    // A wrong extension is refused before any evaluation.
    cartpole()
        .args([
            "robustness",
            "--model",
            "models/q-table.json",
            "--vary",
            "push-force",
        ])
        .args(["--levels", "0", "--plot"])
        .arg(dir.path().join("curves.pdf"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("plots are .svg or .png files"));
}

#[test]
fn the_gif_labels_each_frame_with_the_task_disturbance_and_step() {
    let dir = tempfile::tempdir().unwrap();
    let gif_path = dir.path().join("episode.gif");
    let frames = |extra: &[&str], name: &str| {
        let path = dir.path().join(name);
        cartpole()
            .args(["evaluate", "--episodes", "1", "--frame-every", "100"])
            .args(["--model", "models/dqn-cartpole-v1", "--animate"])
            .arg(&path)
            .args(extra)
            .assert()
            .success();
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::RGBA);
        let mut decoder = options
            .read_info(std::fs::File::open(&path).unwrap())
            .unwrap();
        let width = u32::from(decoder.width());
        let mut out = Vec::new();
        while let Some(frame) = decoder.read_next_frame().unwrap() {
            out.push(dark_pixels(&frame.buffer, width, 4, 0..22));
        }
        out
    };
    let plain = frames(&[], "episode.gif");
    assert_eq!(plain.len(), 6, "frames at steps 0, 100, ..., 500");
    assert!(
        plain.iter().all(|&d| d > 100),
        "caption and step count as text: {plain:?}"
    );
    // The caption names the disturbance: a longer caption darkens more of the top rows.
    let pushed = frames(
        &["--push-probability", "0.01", "--push-force", "5"],
        "pushed.gif",
    );
    assert!(pushed[0] > plain[0], "{} vs {}", pushed[0], plain[0]);
    assert!(gif_path.exists());
}

const TINY: &str = "total_timesteps = 1200\nlearning_starts = 200\ntrain_frequency = 100\n\
gradient_steps = 8\nbuffer_size = 2000\neval_interval = 300\neval_episodes = 5\n\
checkpoint_interval = 600\n[network]\nhidden = [24, 24]\n";

#[test]
fn plot_run_draws_a_run_and_the_median_and_band_of_many() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(&config, TINY).unwrap();
    let train = |extra: &[&str], out: &str| {
        cartpole()
            .args(["train-dqn", "--config"])
            .arg(&config)
            .arg("--out")
            .arg(dir.path().join(out))
            .args(extra)
            .assert()
            .success();
    };
    train(&[], "one");
    train(&["--seeds", "0..3"], "many");
    let plot = |run: &str, out: &str| {
        let path = dir.path().join(out);
        cartpole()
            .arg("plot-run")
            .arg(dir.path().join(run))
            .arg("--out")
            .arg(&path)
            .assert()
            .success()
            .stdout(predicate::str::contains("wrote"));
        path
    };
    let one = std::fs::read_to_string(plot("one", "one.svg")).unwrap();
    for text in [
        "cartpole: one",
        "training episode return",
        "greedy evaluation mean",
        "epsilon",
        "training loss",
        "environment steps",
    ] {
        assert!(one.contains(text), "{text} missing");
    }
    assert!(!one.contains("median"));
    let many = std::fs::read_to_string(plot("many", "many.svg")).unwrap();
    assert!(many.contains("(3 runs)") && many.contains("greedy evaluation mean: median"));
    assert!(many.contains("interquartile range"));
    let iqm = dir.path().join("iqm.svg");
    cartpole()
        .arg("plot-run")
        .arg(dir.path().join("many"))
        .args(["--iqm", "--out"])
        .arg(&iqm)
        .assert()
        .success();
    let iqm = std::fs::read_to_string(iqm).unwrap();
    assert!(iqm.contains("greedy evaluation mean: IQM") && iqm.contains("95% interval of the IQM"));
    assert!(!iqm.contains("median"));
    let ((w, _), rgb) = read_png(&plot("many", "many.png"));
    assert!(dark_pixels(&rgb, w, 3, 0..30) > 200, "no title text drawn");
    // Not a run folder, and an existing output.
    cartpole()
        .arg("plot-run")
        .arg(dir.path())
        .args(["--out", "x.svg"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("holds no training run"));
    cartpole()
        .arg("plot-run")
        .arg(dir.path().join("one"))
        .arg("--out")
        .arg(dir.path().join("one.svg"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("exists already"));
}
