//! The `cartpole` binary: parse the command line, run it, print any error with its causes.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    keep_freed_blocks();
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // Each cause once: many messages already quote their source.
            let mut message = e.to_string();
            for cause in e.chain().skip(1) {
                let cause = cause.to_string();
                if !message.contains(&cause) {
                    message = format!("{message}: {cause}");
                }
            }
            eprintln!("error: {message}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// glibc's malloc hands a freed block above its mmap threshold back to the kernel and maps a
/// new one on the next allocation; training frees and allocates tensor buffers of a few MB
/// every step, so by default much of MountainCar's DQN time would go to the kernel mapping and
/// zeroing pages. Blocks up to 32 MiB (glibc's largest threshold) stay in the heap, and the
/// heap is trimmed only when 256 MiB lie free at its top. Results are unchanged: only where
/// memory comes from.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn keep_freed_blocks() {
    // glibc's malloc.h: M_TRIM_THRESHOLD -1, M_MMAP_THRESHOLD -3.
    unsafe extern "C" {
        fn mallopt(param: std::ffi::c_int, value: std::ffi::c_int) -> std::ffi::c_int;
    }
    // SAFETY: mallopt only sets malloc's parameters; it is called before any other thread
    // starts.
    unsafe {
        mallopt(-3, 32 << 20);
        mallopt(-1, 256 << 20);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn keep_freed_blocks() {}
