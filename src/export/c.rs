//! A network model as C99: a header and a source file, the numbers as `static const float`
//! arrays written as exact hexadecimal literals, one function from an observation to the
//! network's outputs and one to the greedy action (an index, or SAC's continuous action). No
//! heap (two scratch arrays on the stack, as wide as the widest layer), nothing but `<math.h>`
//! (`fmaf`, and `tanhf` for a tanh network or SAC's squashing).

use std::path::{Path, PathBuf};

use super::{ExportError, Head, Network, check_name};
use crate::learners::population::network::Activation;

/// The two files of an export.
#[derive(Debug, Clone, PartialEq)]
pub struct CFiles {
    /// `NAME.h`.
    pub header: String,
    /// `NAME.c`.
    pub source: String,
}

/// `v` as a C hexadecimal float literal that reads back as exactly `v` (`0x1.800000p-3f`).
pub fn hex_float(v: f32) -> String {
    let bits = v.to_bits();
    let sign = if bits >> 31 == 1 { "-" } else { "" };
    let exponent = ((bits >> 23) & 0xff) as i32;
    // 23 bits of mantissa, shifted onto 24 (six hexadecimal digits).
    let mantissa = (bits & 0x7f_ffff) << 1;
    match exponent {
        0 if mantissa == 0 => format!("{sign}0x0p+0f"),
        0 => format!("{sign}0x0.{mantissa:06x}p-126f"),
        e => format!("{sign}0x1.{mantissa:06x}p{:+}f", e - 127),
    }
}

/// A comment's text with nothing that would end the comment.
fn commented(text: &str) -> String {
    text.replace("*/", "* /")
}

/// An array definition, eight numbers to a line.
fn array(out: &mut String, comment: &str, name: &str, values: &[f32]) {
    if !comment.is_empty() {
        out.push_str(&format!("/* {} */\n", commented(comment)));
    }
    out.push_str(&format!(
        "static const float {name}[{}] = {{\n",
        values.len()
    ));
    for line in values.chunks(8) {
        let numbers: Vec<String> = line.iter().map(|&v| hex_float(v)).collect();
        out.push_str(&format!("    {},\n", numbers.join(", ")));
    }
    out.push_str("};\n\n");
}

/// The header and source of `network` with the identifier prefix `name` (checked by
/// [`super::check_name`]), `model` being the path it was read from, named in their comments.
pub fn files(network: &Network, name: &str, model: &str) -> CFiles {
    let upper = name.to_ascii_uppercase();
    let what = format!(
        "the greedy policy of a {} model of {}, exported from '{}' by `cartpole export --format c` (cartpole-rl {})",
        network.learner,
        network.task,
        commented(model),
        env!("CARGO_PKG_VERSION")
    );
    // The outputs' count's macro, and the declarations that differ between the heads.
    let (count, declarations) = match network.head {
        Head::Discrete => {
            let actions: Vec<String> = network
                .actions
                .iter()
                .enumerate()
                .map(|(a, n)| format!("{n} ({a})"))
                .collect();
            (
                format!("{upper}_ACTIONS"),
                format!(
                    "/* Actions, in order: {actions}. */
#define {upper}_ACTIONS {outputs}

#ifdef __cplusplus
extern \"C\" {{
#endif

/* The network's outputs for one observation (its action values or scores): the greedy action
 * is the largest. */
void {name}_outputs(const float observation[{upper}_INPUTS], float outputs[{upper}_ACTIONS]);

/* The greedy action for one observation: the index of the largest output, ties to the lowest. */
int {name}_act(const float observation[{upper}_INPUTS]);
",
                    actions = actions.join(", "),
                    outputs = network.outputs(),
                ),
            )
        }
        Head::Squashed { low, high } => (
            format!("{upper}_OUTPUTS"),
            format!(
                "/* Outputs: the mean and the log standard deviation of SAC's Gaussian before its tanh. */
#define {upper}_OUTPUTS {outputs}
/* The continuous action's bounds ({low} and {high}). */
#define {upper}_LOW ({low_hex})
#define {upper}_HIGH ({high_hex})

#ifdef __cplusplus
extern \"C\" {{
#endif

/* The network's outputs for one observation. */
void {name}_outputs(const float observation[{upper}_INPUTS], float outputs[{upper}_OUTPUTS]);

/* The action for one observation, the deterministic one: LOW + 0.5 (tanhf(mean) + 1) (HIGH -
 * LOW), each operation rounded to a float. */
float {name}_act(const float observation[{upper}_INPUTS]);
",
                outputs = network.outputs(),
                low_hex = hex_float(low),
                high_hex = hex_float(high),
            ),
        ),
    };
    let header = format!(
        "/* {name}.h: {what}. */
#ifndef {upper}_H
#define {upper}_H

/* Observed values, in order: {obs}. */
#define {upper}_INPUTS {inputs}
{declarations}
#ifdef __cplusplus
}}
#endif

#endif
",
        obs = network.observation.join(", "),
        inputs = network.inputs(),
    );

    let mut source = format!(
        "/* {name}.c: {what}.
 *
 * It computes what the Rust policy computes, operation for operation: the observation scaled as
 * (x - offset) * scale where the model scales it, then every layer's sum of products over its
 * inputs in order, each a fused multiply-add onto an accumulator that starts at 0 (a layer of
 * one or two inputs: the products rounded, then added), then the bias, then the nonlinearity
 * ({activation}) after every layer but the last. Compile it without -ffast-math, which would let
 * the compiler reorder that arithmetic. Where fmaf is exact (a
 * floating-point unit with fused multiply-add, or a correct library fmaf) and tanhf is the one
 * the Rust program used (glibc's), the outputs are the Rust policy's bit for bit.
 */
#include <math.h>

#include \"{name}.h\"

",
        activation = match network.activation {
            Activation::Relu => "ReLU",
            Activation::Tanh => "tanh",
        },
    );
    if let Some((offset, scale)) = &network.input_scale {
        array(
            &mut source,
            "The observation's scaling: (x - offset) * scale.",
            &format!("{name}_offset"),
            offset,
        );
        array(&mut source, "", &format!("{name}_scale"), scale);
    }
    for (k, l) in network.layers.iter().enumerate() {
        array(
            &mut source,
            &format!(
                "Layer {k}: {} inputs x {} outputs, row-major [input][output].",
                l.inputs, l.outputs
            ),
            &format!("{name}_w{k}"),
            &l.weight,
        );
        array(&mut source, "", &format!("{name}_b{k}"), &l.bias);
    }
    source.push_str(&format!(
        "/* a * b rounded to a float, never fused into a following addition whatever the compiler's
 * -ffp-contract. */
static float {name}_product(float a, float b)
{{
    volatile float p = a * b;
    return p;
}}

/* y = activation(x W + b); activation 0 none, 1 ReLU (NaN kept), 2 tanh. One or two inputs'
 * products are rounded and added as the Rust side's matrix product adds them; more are
 * accumulated in order with fused multiply-adds from 0. */
static void {name}_layer(const float *x, int inputs, const float *w, const float *b, int outputs,
                         int activation, float *y)
{{
    int j, k;
    for (j = 0; j < outputs; j++) {{
        float acc = 0.0f;
        if (inputs == 1) {{
            acc = {name}_product(x[0], w[j]);
        }} else if (inputs == 2) {{
            acc = {name}_product(x[1], w[outputs + j]) + {name}_product(x[0], w[j]);
        }} else {{
            for (k = 0; k < inputs; k++) {{
                acc = fmaf(x[k], w[k * outputs + j], acc);
            }}
        }}
        acc = acc + b[j];
        if (activation == 1) {{
            y[j] = (acc > 0.0f || acc != acc) ? acc : 0.0f;
        }} else if (activation == 2) {{
            y[j] = tanhf(acc);
        }} else {{
            y[j] = acc;
        }}
    }}
}}

void {name}_outputs(const float observation[{upper}_INPUTS], float outputs[{count}])
{{
    float a[{widest}];
    float b[{widest}];
    int i;
    for (i = 0; i < {upper}_INPUTS; i++) {{
        a[i] = {scaled};
    }}
",
        widest = network.widest(),
        scaled = if network.input_scale.is_some() {
            format!("(observation[i] - {name}_offset[i]) * {name}_scale[i]")
        } else {
            "observation[i]".to_string()
        },
    ));
    let activation = match network.activation {
        Activation::Relu => 1,
        Activation::Tanh => 2,
    };
    let last = network.layers.len() - 1;
    for (k, l) in network.layers.iter().enumerate() {
        let (from, to, act) = match (k == last, k % 2) {
            (true, 0) => ("a", "outputs", 0),
            (true, _) => ("b", "outputs", 0),
            (false, 0) => ("a", "b", activation),
            (false, _) => ("b", "a", activation),
        };
        source.push_str(&format!(
            "    {name}_layer({from}, {}, {name}_w{k}, {name}_b{k}, {}, {act}, {to});\n",
            l.inputs, l.outputs
        ));
    }
    source.push_str(&match network.head {
        Head::Discrete => format!(
            "}}

int {name}_act(const float observation[{upper}_INPUTS])
{{
    float q[{upper}_ACTIONS];
    int a, best = 0;
    {name}_outputs(observation, q);
    for (a = 1; a < {upper}_ACTIONS; a++) {{
        if (q[a] > q[best]) {{
            best = a;
        }}
    }}
    return best;
}}
"
        ),
        Head::Squashed { .. } => format!(
            "}}

float {name}_act(const float observation[{upper}_INPUTS])
{{
    float out[{upper}_OUTPUTS];
    float t;
    {name}_outputs(observation, out);
    t = tanhf(out[0]);
    return {upper}_LOW + {name}_product({name}_product(0.5f, t + 1.0f), {upper}_HIGH - {upper}_LOW);
}}
"
        ),
    });
    CFiles { header, source }
}

/// Writes `dir/NAME.h` and `dir/NAME.c` for `network` read from `model` (the folder made if
/// missing; files there already refused unless `overwrite`, each written whole or not at all),
/// returning their paths.
pub fn write(
    network: &Network,
    name: &str,
    model: &Path,
    dir: &Path,
    overwrite: bool,
) -> Result<[PathBuf; 2], ExportError> {
    check_name(name)?;
    let paths = [dir.join(format!("{name}.h")), dir.join(format!("{name}.c"))];
    for p in &paths {
        crate::store::output::check_file(p, overwrite)?;
    }
    let files = files(network, name, &model.display().to_string());
    crate::store::create_dir_all(dir)?;
    crate::store::write_atomic(&paths[0], files.header.as_bytes())?;
    crate::store::write_atomic(&paths[1], files.source.as_bytes())?;
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_floats_are_exact() {
        assert_eq!(hex_float(1.0), "0x1.000000p+0f");
        assert_eq!(hex_float(0.5), "0x1.000000p-1f");
        assert_eq!(hex_float(-3.0), "-0x1.800000p+1f");
        assert_eq!(hex_float(0.0), "0x0p+0f");
        assert_eq!(hex_float(-0.0), "-0x0p+0f");
        assert_eq!(hex_float(f32::from_bits(1)), "0x0.000002p-126f");
        assert_eq!(hex_float(f32::MAX), "0x1.fffffep+127f");
        // The literal's value, read back by hand, is the number's.
        for v in [0.1f32, -1.234_567e-20, 3.402_823e38, 1.0e-40, 24.75] {
            let text = hex_float(v);
            let body = text.trim_start_matches('-').trim_end_matches('f');
            let (mantissa, exponent) = body.split_once('p').unwrap();
            let (lead, digits) = mantissa.trim_start_matches("0x").split_once('.').unwrap();
            let fraction = u32::from_str_radix(digits, 16).unwrap();
            let value = (f64::from(lead.parse::<u8>().unwrap())
                + f64::from(fraction) / 2f64.powi(24))
                * 2f64.powi(exponent.parse::<i32>().unwrap());
            let value = if text.starts_with('-') { -value } else { value };
            assert_eq!(value as f32, v, "{text}");
        }
    }
}
