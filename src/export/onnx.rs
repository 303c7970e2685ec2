//! A network model as an ONNX graph (opset 17): the input `observation` (`[batch, inputs]`,
//! float), the observation's scaling where the model has one (`Sub`, `Mul`), every layer as
//! `MatMul` then `Add` (a layer of one or two inputs as `Mul`s of its input's columns, added, as
//! the Rust side computes it) then `Relu` or `Tanh` but after the last, the output `outputs`
//! (`[batch, actions]`) and beside it `action` (`ArgMax` over the actions, the first of equal
//! ones: int64 `[batch]`; for SAC's actor, whose `outputs` are `[batch, 2]`, the continuous
//! action `low + 0.5 (tanh(mean) + 1) (high - low)`: float `[batch, 1]`). The protocol buffer is
//! written here, field by field, as `onnx.proto` numbers them.

use std::path::{Path, PathBuf};

use super::{ExportError, Head, Network, check_name};
use crate::learners::population::network::Activation;

/// The ONNX operator set the graph uses.
pub const OPSET: i64 = 17;
/// The ONNX IR version of that operator set.
const IR_VERSION: i64 = 8;
/// `TensorProto.DataType` FLOAT and INT64.
const FLOAT: i64 = 1;
const INT64: i64 = 7;

/// A protocol-buffer message under construction.
#[derive(Default)]
struct Message(Vec<u8>);

impl Message {
    fn varint(&mut self, mut v: u64) {
        while v >= 0x80 {
            self.0.push((v as u8 & 0x7f) | 0x80);
            v >>= 7;
        }
        self.0.push(v as u8);
    }

    fn key(&mut self, field: u32, wire: u32) {
        self.varint(u64::from(field << 3 | wire));
    }

    fn int(&mut self, field: u32, v: i64) -> &mut Self {
        self.key(field, 0);
        self.varint(v as u64);
        self
    }

    fn bytes(&mut self, field: u32, b: &[u8]) -> &mut Self {
        self.key(field, 2);
        self.varint(b.len() as u64);
        self.0.extend_from_slice(b);
        self
    }

    fn text(&mut self, field: u32, s: &str) -> &mut Self {
        self.bytes(field, s.as_bytes())
    }

    fn message(&mut self, field: u32, m: &Message) -> &mut Self {
        self.bytes(field, &m.0)
    }
}

/// A `TensorProto` of floats named `name` with dimensions `dims`, the values as raw
/// little-endian bytes (exact).
fn tensor(name: &str, dims: &[usize], values: &[f32]) -> Message {
    let mut t = Message::default();
    for &d in dims {
        t.int(1, d as i64);
    }
    t.int(2, FLOAT);
    t.text(8, name);
    let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    t.bytes(9, &raw);
    t
}

/// A tensor dimension: a size, or a name for one the runtime is given (the batch).
enum Dim {
    Size(usize),
    Named(&'static str),
}

/// A `ValueInfoProto` of a tensor of `elem` with dimensions `dims`.
fn value_info(name: &str, elem: i64, dims: &[Dim]) -> Message {
    let mut shape = Message::default();
    for d in dims {
        let mut dim = Message::default();
        match d {
            Dim::Size(n) => dim.int(1, *n as i64),
            Dim::Named(param) => dim.text(2, param),
        };
        shape.message(1, &dim);
    }
    let mut tensor_type = Message::default();
    tensor_type.int(1, elem).message(2, &shape);
    let mut ty = Message::default();
    ty.message(1, &tensor_type);
    let mut v = Message::default();
    v.text(1, name).message(2, &ty);
    v
}

/// A `NodeProto` of `op` from `inputs` to `outputs`, with integer attributes.
fn node(op: &str, inputs: &[&str], outputs: &[&str], ints: &[(&str, i64)]) -> Message {
    let mut n = Message::default();
    for i in inputs {
        n.text(1, i);
    }
    for o in outputs {
        n.text(2, o);
    }
    n.text(3, &format!("{}_{}", op, outputs[0]));
    n.text(4, op);
    for (name, value) in ints {
        // AttributeProto: name 1, i 3, type 20 (INT = 2).
        let mut a = Message::default();
        a.text(1, name).int(3, *value).int(20, 2);
        n.message(5, &a);
    }
    n
}

/// The ONNX model of `network`, `model` being the path it was read from (its `doc_string`).
pub fn model(network: &Network, model: &str) -> Vec<u8> {
    let mut graph = Message::default();
    let mut x = "observation".to_string();
    if let Some((offset, scale)) = &network.input_scale {
        graph.message(5, &tensor("offset", &[offset.len()], offset));
        graph.message(5, &tensor("scale", &[scale.len()], scale));
        graph.message(1, &node("Sub", &[&x, "offset"], &["centred"], &[]));
        graph.message(1, &node("Mul", &["centred", "scale"], &["scaled"], &[]));
        x = "scaled".into();
    }
    let last = network.layers.len() - 1;
    for (k, l) in network.layers.iter().enumerate() {
        let b = format!("b{k}");
        graph.message(5, &tensor(&b, &[l.outputs], &l.bias));
        let product = format!("product{k}");
        if l.inputs <= 2 {
            // As the Rust side's matrix product sums one or two inputs: each product rounded,
            // then added (a runtime's MatMul would fuse them).
            let columns: Vec<String> = (0..l.inputs).map(|i| format!("x{k}_{i}")).collect();
            if l.inputs == 2 {
                let outputs: Vec<&str> = columns.iter().map(String::as_str).collect();
                graph.message(1, &node("Split", &[&x], &outputs, &[("axis", 1)]));
            }
            let mut products = Vec::new();
            for (i, (column, row_weights)) in
                columns.iter().zip(l.weight.chunks(l.outputs)).enumerate()
            {
                let row = format!("w{k}_{i}");
                graph.message(5, &tensor(&row, &[1, l.outputs], row_weights));
                let column = if l.inputs == 2 { column } else { &x };
                let p = format!("product{k}_{i}");
                graph.message(1, &node("Mul", &[column, &row], &[&p], &[]));
                products.push(p);
            }
            match products.as_slice() {
                [one] => graph.message(1, &node("Identity", &[one], &[&product], &[])),
                [first, second] => {
                    graph.message(1, &node("Add", &[second, first], &[&product], &[]))
                }
                _ => unreachable!("one or two inputs"),
            };
        } else {
            let w = format!("w{k}");
            graph.message(5, &tensor(&w, &[l.inputs, l.outputs], &l.weight));
            graph.message(1, &node("MatMul", &[&x, &w], &[&product], &[]));
        }
        if k == last {
            graph.message(1, &node("Add", &[&product, &b], &["outputs"], &[]));
        } else {
            let (sum, hidden) = (format!("sum{k}"), format!("hidden{k}"));
            graph.message(1, &node("Add", &[&product, &b], &[&sum], &[]));
            let op = match network.activation {
                Activation::Relu => "Relu",
                Activation::Tanh => "Tanh",
            };
            graph.message(1, &node(op, &[&sum], &[&hidden], &[]));
            x = hidden;
        }
    }
    match network.head {
        Head::Discrete => {
            graph.message(
                1,
                &node(
                    "ArgMax",
                    &["outputs"],
                    &["action"],
                    &[("axis", 1), ("keepdims", 0), ("select_last_index", 0)],
                ),
            );
        }
        Head::Squashed { low, high } => {
            // SB3's unscale_action in the Rust side's order: 0.5 (t + 1), times (high - low),
            // plus low.
            for (name, value) in [
                ("one", 1.0),
                ("half", 0.5),
                ("range", high - low),
                ("low", low),
            ] {
                graph.message(5, &tensor(name, &[1], &[value]));
            }
            graph.message(
                1,
                &node("Split", &["outputs"], &["mean", "log_std"], &[("axis", 1)]),
            );
            for (op, inputs, output) in [
                ("Tanh", &["mean"][..], "squashed"),
                ("Add", &["squashed", "one"], "shifted"),
                ("Mul", &["half", "shifted"], "unit"),
                ("Mul", &["unit", "range"], "spread"),
                ("Add", &["low", "spread"], "action"),
            ] {
                graph.message(1, &node(op, inputs, &[output], &[]));
            }
        }
    }
    graph.text(2, &format!("{}_{}", network.learner, network.task));
    graph.message(
        11,
        &value_info(
            "observation",
            FLOAT,
            &[Dim::Named("batch"), Dim::Size(network.inputs())],
        ),
    );
    graph.message(
        12,
        &value_info(
            "outputs",
            FLOAT,
            &[Dim::Named("batch"), Dim::Size(network.outputs())],
        ),
    );
    graph.message(
        12,
        &match network.head {
            Head::Discrete => value_info("action", INT64, &[Dim::Named("batch")]),
            Head::Squashed { .. } => {
                value_info("action", FLOAT, &[Dim::Named("batch"), Dim::Size(1)])
            }
        },
    );
    let mut opset = Message::default();
    opset.text(1, "").int(2, OPSET);
    let mut m = Message::default();
    m.int(1, IR_VERSION)
        .text(2, "cartpole-rl")
        .text(3, env!("CARGO_PKG_VERSION"))
        .message(7, &graph)
        .message(8, &opset)
        .text(
            6,
            &format!(
                "The greedy policy of a {} model of {} (observed values {}; actions {}), exported from '{}'.",
                network.learner,
                network.task,
                network.observation.join(", "),
                match network.head {
                    Head::Discrete => network.actions.join(", "),
                    Head::Squashed { low, high } => format!("one continuous action from {low} to {high}"),
                },
                model
            ),
        );
    m.0
}

/// Writes `dir/NAME.onnx` for `network` read from `model` (the folder made if missing; a file
/// there already refused unless `overwrite`; written whole or not at all), returning its path.
pub fn write(
    network: &Network,
    name: &str,
    model_path: &Path,
    dir: &Path,
    overwrite: bool,
) -> Result<PathBuf, ExportError> {
    check_name(name)?;
    let path = dir.join(format!("{name}.onnx"));
    crate::store::output::check_file(&path, overwrite)?;
    let bytes = model(network, &model_path.display().to_string());
    crate::store::create_dir_all(dir)?;
    crate::store::write_atomic(&path, &bytes)?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varints_and_fields_are_protocol_buffers() {
        let mut m = Message::default();
        m.int(1, 150);
        assert_eq!(m.0, [0x08, 0x96, 0x01]);
        let mut m = Message::default();
        m.text(2, "testing");
        assert_eq!(m.0, b"\x12\x07testing");
        // A negative int64 is ten bytes, two's complement.
        let mut m = Message::default();
        m.int(1, -1);
        assert_eq!(m.0.len(), 11);
    }
}
