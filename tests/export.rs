//! `cartpole export --format c`: the C source of every kind of network model, compiled with the
//! host's C compiler, gives the Rust policy's outputs bit for bit and its actions (SAC's
//! continuous ones, bit for bit too) on a million states; compiled for a Cortex-M4 and run under
//! QEMU, its actions on ten thousand (with its size and instructions per action); and bad input
//! is refused by name.

mod common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use cartpole_rl::export::Head;
use cartpole_rl::export::c::hex_float;
use cartpole_rl::learners::dqn::checkpoint;
use cartpole_rl::learners::dqn::config::Backend;
use cartpole_rl::learners::load_model;
use cartpole_rl::rng;
use common::{cartpole, json_of, refused};

/// A program that reads a count and that many observations from stdin and writes each one's
/// outputs and action to stdout: the greedy action's index, or SAC's continuous action (an
/// export of SAC's actor has `POLICY_OUTPUTS` where the others have `POLICY_ACTIONS`).
const HARNESS: &str = r#"
#include <stdio.h>
#include "policy.h"

#ifdef POLICY_ACTIONS
#define OUTPUTS POLICY_ACTIONS
typedef int action_t;
#else
#define OUTPUTS POLICY_OUTPUTS
typedef float action_t;
#endif

int main(void)
{
    unsigned int n, i;
    float observation[POLICY_INPUTS];
    float outputs[OUTPUTS];
    action_t action;
    if (fread(&n, sizeof n, 1, stdin) != 1) {
        return 2;
    }
    for (i = 0; i < n; i++) {
        if (fread(observation, sizeof(float), POLICY_INPUTS, stdin) != POLICY_INPUTS) {
            return 3;
        }
        policy_outputs(observation, outputs);
        action = policy_act(observation);
        fwrite(outputs, sizeof(float), OUTPUTS, stdout);
        fwrite(&action, sizeof action, 1, stdout);
    }
    return 0;
}
"#;

const STATES: usize = 1_000_000;

/// Exports `model` into `dir` and builds the harness against it, strictly (C99, every warning
/// an error).
fn build(model: &Path, dir: &Path) -> PathBuf {
    let out = dir.to_str().unwrap();
    let report = json_of(&[
        "export",
        "--model",
        model.to_str().unwrap(),
        "--format",
        "c",
        "--out",
        out,
    ]);
    assert_eq!(report["files"][1], dir.join("policy.c").to_str().unwrap());
    std::fs::write(dir.join("harness.c"), HARNESS).unwrap();
    let exe = dir.join("harness");
    let cc = Command::new("cc")
        .args([
            "-std=c99",
            "-pedantic",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-O2",
        ])
        .arg(dir.join("harness.c"))
        .arg(dir.join("policy.c"))
        .arg("-I")
        .arg(dir)
        .arg("-o")
        .arg(&exe)
        .arg("-lm")
        .output()
        .expect("a C compiler, cc");
    assert!(
        cc.status.success(),
        "{}",
        String::from_utf8_lossy(&cc.stderr)
    );
    exe
}

/// Observations drawn uniformly from half again the task's plausible range of every value.
fn states(ranges: &[(f64, f64)], seed: u64) -> Vec<f32> {
    let mut r = rng::seeded(seed);
    (0..STATES)
        .flat_map(|_| {
            ranges
                .iter()
                .map(|&(lo, hi)| {
                    let (mid, half) = ((lo + hi) / 2.0, (hi - lo) * 0.75);
                    rng::uniform(&mut r, mid - half, mid + half) as f32
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The exported policy of `model` against the Rust one on a million states: every output's
/// bits and every action equal (a continuous one in its bits).
fn agrees(model: &Path) {
    let dir = tempfile::tempdir().unwrap();
    let bounds = match cartpole_rl::export::Network::load(model).unwrap().head {
        Head::Discrete => None,
        Head::Squashed { low, high } => Some((low, high)),
    };
    let exe = build(model, dir.path());
    let device = Backend::Flex.device();
    let loaded = checkpoint::load(model, &device).unwrap();
    let task = *loaded.metadata.config.task();
    let (inputs, actions) = (task.obs_dim(), loaded.network.outputs());
    let observations = states(task.obs_ranges(), 7);

    let mut child = Command::new(&exe)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let bytes: Vec<u8> = (STATES as u32)
        .to_le_bytes()
        .into_iter()
        .chain(observations.iter().flat_map(|v| v.to_le_bytes()))
        .collect();
    let writer = std::thread::spawn(move || stdin.write_all(&bytes));
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    assert!(out.status.success(), "{}", model.display());
    let row = 4 * (actions + 1);
    assert_eq!(out.stdout.len(), STATES * row);
    let word = |b: &[u8]| u32::from_le_bytes(b.try_into().unwrap());

    let mut policy = load_model(model).unwrap().policy;
    let (mut differing, mut acted_otherwise) = (0, 0);
    let batch = 10_000;
    for (start, chunk) in (0..STATES)
        .step_by(batch)
        .zip(observations.chunks(batch * inputs))
    {
        let rows = chunk.len() / inputs;
        let values = loaded
            .network
            .forward(loaded.network.input(chunk.to_vec(), rows, &device))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        // The actions as the C side writes them: an int, or a float's bits.
        let acted: Vec<u32> = match bounds {
            None => {
                let mut greedy = vec![0usize; rows];
                policy.act_batch(chunk, &mut greedy);
                greedy.into_iter().map(|a| a as u32).collect()
            }
            Some(bounds) => {
                let mut continuous = vec![0.0f32; rows];
                policy.act_batch_continuous(chunk, bounds, &mut continuous);
                continuous.into_iter().map(f32::to_bits).collect()
            }
        };
        for i in 0..rows {
            let c = &out.stdout[(start + i) * row..(start + i + 1) * row];
            for a in 0..actions {
                if word(&c[4 * a..4 * a + 4]) != values[i * actions + a].to_bits() {
                    differing += 1;
                }
            }
            if word(&c[4 * actions..]) != acted[i] {
                acted_otherwise += 1;
            }
        }
    }
    // One observation at a time, as a rig's loop asks (the matrix product takes another path
    // for a single row), the outputs are the same.
    for i in 0..1_000 {
        let one = loaded
            .network
            .forward(loaded.network.input(
                observations[i * inputs..(i + 1) * inputs].to_vec(),
                1,
                &device,
            ))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let c = &out.stdout[i * row..(i + 1) * row];
        for (a, v) in one.iter().enumerate() {
            if word(&c[4 * a..4 * a + 4]) != v.to_bits() {
                differing += 1;
            }
        }
    }
    assert_eq!(
        (differing, acted_otherwise),
        (0, 0),
        "{}: outputs differing in their bits, actions differing, of {STATES} states",
        model.display()
    );
}

#[test]
fn shipped_dqns_act_in_c_as_in_rust() {
    // ReLU networks; MountainCar's scales its observation.
    for model in ["models/dqn-cartpole-v1", "models/dqn-mountain-car-v0"] {
        agrees(&Path::new(env!("CARGO_MANIFEST_DIR")).join(model));
    }
}

#[test]
fn every_other_learners_network_acts_in_c_as_in_rust() {
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str], name: &str| -> PathBuf {
        let out = dir.path().join(name);
        let mut all = args.to_vec();
        all.extend(["--out", out.to_str().unwrap()]);
        cartpole().args(&all).assert().success();
        out.join("best")
    };
    // PPO's policy (tanh), a genetic algorithm's network and behaviour cloning's.
    agrees(&run(&["train-pg", "--seed", "0"], "ppo"));
    agrees(&run(&["train-ga", "--seed", "0"], "ga"));
    agrees(&run(
        &["train-imitation", "--method", "bc", "--seed", "0"],
        "bc",
    ));
    // SAC's actor (ReLU, two outputs), its torque squashed onto Pendulum's bounds; a short run
    // of the shipped config, since what is compared is the arithmetic.
    agrees(&run(
        &[
            "train-pg",
            "--method",
            "sac",
            "--env",
            "pendulum",
            "--total-timesteps",
            "400",
            "--seed",
            "0",
        ],
        "sac",
    ));
}

/// The Cortex-M4 program: every state's outputs (as bits) and action on a line, then the
/// SysTick ticks of a calibration loop of exactly 1,000,000 instructions and of acting on every
/// state once more.
const M4_MAIN: &str = r#"
#include <stdio.h>
#include <string.h>
#include "policy.h"
#include "states.h"

#define SYST_CSR (*(volatile unsigned int *)0xE000E010u)
#define SYST_RVR (*(volatile unsigned int *)0xE000E014u)
#define SYST_CVR (*(volatile unsigned int *)0xE000E018u)

int main(void)
{
    static char buffer[4096];
    unsigned int i, a, n = 10000, start, calibration, acting;
    unsigned int bits[POLICY_ACTIONS];
    float outputs[POLICY_ACTIONS];
    volatile int sink = 0;
    setvbuf(stdout, buffer, _IOFBF, sizeof buffer);
    for (i = 0; i < STATES; i++) {
        policy_outputs(states[i], outputs);
        memcpy(bits, outputs, sizeof bits);
        for (a = 0; a < POLICY_ACTIONS; a++) {
            printf("%08x ", bits[a]);
        }
        printf("%d\n", policy_act(states[i]));
    }
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0;
    SYST_CSR = 5;
    start = SYST_CVR;
    __asm volatile("1:\n\t.rept 98\n\tnop\n\t.endr\n\tsubs %0, %0, #1\n\tbne 1b\n\t" : "+r"(n));
    calibration = (start - SYST_CVR) & 0xFFFFFFu;
    start = SYST_CVR;
    for (i = 0; i < STATES; i++) {
        sink += policy_act(states[i]);
    }
    acting = (start - SYST_CVR) & 0xFFFFFFu;
    printf("ticks %u %u\n", calibration, acting);
    return 0;
}
"#;

const M4_STATES: usize = 10_000;
const M4_FLAGS: [&str; 6] = [
    "-mcpu=cortex-m4",
    "-mthumb",
    "-mfpu=fpv4-sp-d16",
    "-mfloat-abi=hard",
    "-std=c99",
    "-O2",
];

/// The export of `model` cross-compiled for a Cortex-M4 and run on QEMU's mps2-an386 against
/// the Rust policy on ten thousand states: `(bytes of code and constants, bytes of data,
/// instructions per action, outputs differing in their bits)`; every action must be equal.
fn on_cortex_m4(model: &Path) -> (u64, u64, f64, usize) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    build(model, d);
    let device = Backend::Flex.device();
    let loaded = checkpoint::load(model, &device).unwrap();
    let task = *loaded.metadata.config.task();
    let (inputs, actions) = (task.obs_dim(), task.actions());
    let observations = &states(task.obs_ranges(), 11)[..M4_STATES * inputs];
    let mut header = format!(
        "#define STATES {M4_STATES}\nstatic const float states[STATES][POLICY_INPUTS] = {{\n"
    );
    for row in observations.chunks(inputs) {
        let row: Vec<String> = row.iter().map(|&v| hex_float(v)).collect();
        header.push_str(&format!("    {{{}}},\n", row.join(", ")));
    }
    header.push_str("};\n");
    std::fs::write(d.join("states.h"), header).unwrap();
    std::fs::write(d.join("main.c"), M4_MAIN).unwrap();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cortex-m4");
    let gcc = |args: &[&std::ffi::OsStr]| {
        let out = Command::new("arm-none-eabi-gcc")
            .args(M4_FLAGS)
            .args(args)
            .current_dir(d)
            .output()
            .expect("Debian's gcc-arm-none-eabi (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    // The policy alone, for its size.
    gcc(&[
        "-c".as_ref(),
        "policy.c".as_ref(),
        "-o".as_ref(),
        "policy.o".as_ref(),
    ]);
    let size = Command::new("arm-none-eabi-size")
        .arg(d.join("policy.o"))
        .output()
        .unwrap();
    let size = String::from_utf8(size.stdout).unwrap();
    let numbers: Vec<u64> = size
        .lines()
        .nth(1)
        .unwrap()
        .split_whitespace()
        .take(3)
        .map(|v| v.parse().unwrap())
        .collect();
    let script = data.join("cortex-m4.ld");
    let startup = data.join("startup.c");
    gcc(&[
        "--specs=rdimon.specs".as_ref(),
        "-nostartfiles".as_ref(),
        "-T".as_ref(),
        script.as_os_str(),
        startup.as_os_str(),
        "main.c".as_ref(),
        "policy.c".as_ref(),
        "-lm".as_ref(),
        "-o".as_ref(),
        "harness.elf".as_ref(),
    ]);
    let run = Command::new("timeout")
        .args([
            "300",
            "qemu-system-arm",
            "-M",
            "mps2-an386",
            "-cpu",
            "cortex-m4",
        ])
        .args(["-nographic", "-monitor", "none", "-serial", "none"])
        .args([
            "-semihosting-config",
            "enable=on,target=native",
            "-icount",
            "shift=0",
        ])
        .args(["-kernel", "harness.elf"])
        .current_dir(d)
        .output()
        .expect("Debian's qemu-system-arm");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = String::from_utf8(run.stdout).unwrap();
    let mut lines = text.lines();
    let values = loaded
        .network
        .forward(
            loaded
                .network
                .input(observations.to_vec(), M4_STATES, &device),
        )
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let mut policy = load_model(model).unwrap().policy;
    let mut greedy = vec![0usize; M4_STATES];
    policy.act_batch(observations, &mut greedy);
    let mut differing = 0;
    for i in 0..M4_STATES {
        let line = lines.next().expect("a line per state");
        let fields: Vec<&str> = line.split_whitespace().collect();
        for a in 0..actions {
            if u32::from_str_radix(fields[a], 16).unwrap() != values[i * actions + a].to_bits() {
                differing += 1;
            }
        }
        assert_eq!(
            fields[actions].parse::<usize>().unwrap(),
            greedy[i],
            "state {i}: {line}"
        );
    }
    let ticks: Vec<f64> = lines
        .next()
        .and_then(|l| l.strip_prefix("ticks "))
        .expect("the ticks")
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let per_action = ticks[1] * 1_000_000.0 / ticks[0] / M4_STATES as f64;
    (numbers[0], numbers[1] + numbers[2], per_action, differing)
}

/// Needs Debian's gcc-arm-none-eabi, libnewlib-arm-none-eabi and qemu-system-arm, which
/// `.ci/run` installs before running it: `cargo test --release --test export -- --ignored
/// --nocapture` prints the figures.
#[test]
#[ignore]
fn the_c_export_acts_as_the_rust_policy_on_a_cortex_m4() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/dqn-cartpole-v1");
    let (code, data, per_action, differing) = on_cortex_m4(&shipped);
    eprintln!(
        "cortex-m4, the shipped CartPole DQN (4-24-24-2): {code} bytes of code and constants, {data} of data, {per_action:.0} instructions per action, {differing} of {} outputs differing in their bits",
        2 * M4_STATES
    );
    // The default network fits in 8 KB, and a ReLU network computes the Rust outputs exactly.
    assert!(code + data <= 8192, "{code} + {data} bytes");
    assert_eq!(differing, 0);
    // A tanh network's tanhf is the C library's (newlib's, not glibc's): the actions are the
    // Rust policy's; its outputs' last bits are reported.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("ppo");
    cartpole()
        .args(["train-pg", "--seed", "0", "--out", run.to_str().unwrap()])
        .assert()
        .success();
    let (code, data, per_action, differing) = on_cortex_m4(&run.join("best"));
    eprintln!(
        "cortex-m4, a PPO policy (4-64-64-2, tanh): {code} bytes of code and constants, {data} of data, {per_action:.0} instructions per action, {differing} of {} outputs differing in their bits",
        2 * M4_STATES
    );
}

#[test]
fn exports_are_refused_by_name_and_never_half_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let export = |model: &'static str, name: &'static str| {
        vec![
            "export", "--model", model, "--format", "c", "--out", out, "--name", name,
        ]
    };
    refused(
        &export("models/q-table.json", "policy"),
        "is a Q-table, not a network model",
    );
    refused(
        &export("models/lqr-cartpole.json", "policy"),
        "is a controller, not a network model",
    );
    refused(
        &export("models/dqn-cartpole-v1", "2fast"),
        "--name '2fast' is not a C identifier",
    );
    refused(&export("models/missing", "policy"), "models/missing");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // An export there already is kept unless --overwrite.
    let args = export("models/dqn-cartpole-v1", "balance");
    cartpole().args(&args).assert().success();
    let source = std::fs::read_to_string(dir.path().join("balance.c")).unwrap();
    assert!(source.contains("int balance_act(const float observation[BALANCE_INPUTS])"));
    refused(&args, "exists already");
    let mut again = args.clone();
    again.push("--overwrite");
    cartpole().args(&again).assert().success();
    assert_eq!(
        std::fs::read_to_string(dir.path().join("balance.c")).unwrap(),
        source
    );
}
