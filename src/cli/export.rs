//! `export`: a network model as source for another program.

use anyhow::Result;
use clap::{Args, ValueEnum};

use std::path::PathBuf;

use cartpole_rl::export::{Network, c, onnx};

use super::print_json;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExportFormat {
    /// C99: NAME.h and NAME.c, the weights as exact constants, no heap, no dependencies but
    /// <math.h>.
    C,
    /// ONNX (opset 17): NAME.onnx, its outputs `outputs` and `action` (the greedy one).
    Onnx,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The model: a network checkpoint (a training folder, a checkpoint folder or its
    /// checkpoint.json) of any learner that writes one (train-dqn, train-ga, train-pg,
    /// train-imitation).
    #[arg(long)]
    pub model: PathBuf,
    /// What to write.
    #[arg(long, value_enum)]
    pub format: ExportFormat,
    /// The folder to write into (made if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The files' name (NAME.h and NAME.c, or NAME.onnx) and the prefix of every C identifier
    /// (NAME_act, NAME_outputs, NAME_INPUTS, NAME_ACTIONS).
    #[arg(long, default_value = "policy")]
    pub name: String,
    /// Replace files written before (by default an existing file is refused).
    #[arg(long)]
    pub overwrite: bool,
    /// Print one JSON object instead of a sentence.
    #[arg(long)]
    pub json: bool,
}

pub(super) fn export(args: ExportArgs) -> Result<()> {
    cartpole_rl::export::check_name(&args.name)?;
    let network = Network::load(&args.model)?;
    let paths = match args.format {
        ExportFormat::C => {
            c::write(&network, &args.name, &args.model, &args.out, args.overwrite)?.to_vec()
        }
        ExportFormat::Onnx => {
            vec![onnx::write(
                &network,
                &args.name,
                &args.model,
                &args.out,
                args.overwrite,
            )?]
        }
    };
    let widths: Vec<usize> = std::iter::once(network.inputs())
        .chain(network.layers.iter().map(|l| l.outputs))
        .collect();
    if args.json {
        return print_json(&serde_json::json!({
            "files": paths,
            "learner": network.learner,
            "task": network.task,
            "layers": widths,
            "parameters": network.parameters(),
            "bytes_of_parameters": 4 * network.parameters(),
        }));
    }
    let layers: Vec<String> = widths.iter().map(usize::to_string).collect();
    let files: Vec<String> = paths.iter().map(|p| format!("'{}'", p.display())).collect();
    println!(
        "wrote {}: the {} model of {} ({} network, {} parameters, {} bytes as float)",
        files.join(" and "),
        network.learner,
        network.task,
        layers.join("-"),
        network.parameters(),
        4 * network.parameters()
    );
    Ok(())
}
