//! Any task drawn in text, for animating an episode in a terminal.
//!
//! A frame is a grid of characters drawn from the task's [`Sketch`]: the ground or hill as `=`,
//! bounds and goals as `|`, poles and links as `o`, carts as `[___]`, joints and the car as `@`,
//! a push as `>>` or `<<` beside the cart, and a status line. Terminal cells are about twice as
//! tall as they are wide, so a row covers twice the world height a column covers in width.

use crate::tasks::{LineKind, Sketch};

/// Columns of a frame.
pub const WIDTH: usize = 72;

/// The frame of a sketch after `step` steps (of `limit`), with the push of the last step (0
/// for none), without terminal control codes.
pub fn frame(sketch: &Sketch, step: u32, limit: Option<u32>, push: f64) -> String {
    let [x0, x1, y0, y1] = sketch.view;
    let cell = (x1 - x0) / WIDTH as f64;
    let rows = (((y1 - y0) / (2.0 * cell)).round() as usize).clamp(6, 30);
    let mut grid = vec![vec![' '; WIDTH]; rows];
    let to_cell = |x: f64, y: f64| -> Option<(usize, usize)> {
        let c = ((x - x0) / cell).floor();
        let r = ((y1 - y) / (2.0 * cell)).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < WIDTH && (r as usize) < rows)
            .then_some((r as usize, c as usize))
    };
    let plot = |grid: &mut Vec<Vec<char>>, x: f64, y: f64, ch: char| {
        if let Some((r, c)) = to_cell(x, y) {
            grid[r][c] = ch;
        }
    };
    for kind in [LineKind::Ground, LineKind::Marker, LineKind::Body] {
        let ch = match kind {
            LineKind::Ground => '=',
            LineKind::Marker => '|',
            LineKind::Body => 'o',
        };
        for line in sketch.lines.iter().filter(|l| l.kind == kind) {
            for w in line.points.windows(2) {
                let ((ax, ay), (bx, by)) = (w[0], w[1]);
                let span = ((bx - ax) / cell)
                    .abs()
                    .max(((by - ay) / (2.0 * cell)).abs());
                let samples = (span * 2.0).ceil().max(1.0) as usize;
                for k in 0..=samples {
                    let t = k as f64 / samples as f64;
                    plot(&mut grid, ax + t * (bx - ax), ay + t * (by - ay), ch);
                }
            }
        }
    }
    for &[bx0, bx1, _, by1] in &sketch.boxes {
        let (Some((r, c0)), Some((_, c1))) = (to_cell(bx0, by1), to_cell(bx1, by1)) else {
            continue;
        };
        for (c, slot) in grid[r].iter_mut().enumerate().take(c1 + 1).skip(c0) {
            *slot = if c == c0 {
                '['
            } else if c == c1 {
                ']'
            } else {
                '_'
            };
        }
        if push != 0.0 {
            let (at, arrow) = if push > 0.0 {
                (c0.checked_sub(3), ">>")
            } else {
                (Some(c1 + 2), "<<")
            };
            if let Some(at) = at {
                for (i, ch) in arrow.chars().enumerate() {
                    if let Some(slot) = grid[r].get_mut(at + i) {
                        *slot = ch;
                    }
                }
            }
        }
    }
    for &(x, y) in &sketch.dots {
        plot(&mut grid, x, y, '@');
    }
    let mut out: String = grid
        .iter()
        .map(|row| row.iter().collect::<String>().trim_end().to_string() + "\n")
        .collect();
    let limit = limit.map_or(String::new(), |l| format!("/{l}"));
    out.push_str(&format!("step {step}{limit}   {}\n", sketch.caption));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::Dynamics as _;
    use crate::tasks::{Task, acrobot, cartpole, mountain_car};

    fn rows(s: &str) -> Vec<&str> {
        s.lines().collect()
    }

    /// Column of the highest `o`.
    fn tip(rows: &[&str]) -> usize {
        rows.iter()
            .find_map(|r| r.find('o'))
            .expect("the pole is drawn")
    }

    fn cart_column(rows: &[&str]) -> usize {
        rows.iter()
            .find_map(|r| Some((r.find('[')? + r.find(']')?) / 2))
            .expect("the cart is drawn")
    }

    #[test]
    fn an_upright_pole_stands_over_the_cart_in_the_middle() {
        let p = cartpole::Params::default();
        let f = frame(&p.sketch(&[0.0; 4]), 3, Some(500), 0.0);
        let r = rows(&f);
        let cart = cart_column(&r);
        assert!((cart as i64 - WIDTH as i64 / 2).abs() <= 2, "{f}");
        assert!((tip(&r) as i64 - cart as i64).abs() <= 1, "{f}");
        assert!(r.last().unwrap().starts_with("step 3/500"), "{f}");
        assert!(r.iter().any(|l| l.contains('|')), "the track's bounds: {f}");
    }

    #[test]
    fn the_pole_leans_the_way_theta_says_and_the_cart_moves_with_x() {
        let p = cartpole::Params::default();
        let right = rows(&frame(&p.sketch(&[1.0, 0.0, 0.2, 0.0]), 0, None, 0.0)).join("\n");
        let r: Vec<&str> = right.lines().collect();
        let cart = cart_column(&r);
        assert!(cart > WIDTH / 2 + 5, "{right}");
        assert!(tip(&r) > cart, "{right}");
        let pushed = frame(&p.sketch(&[0.0; 4]), 0, None, 5.0);
        assert!(pushed.contains(">>"), "{pushed}");
    }

    #[test]
    fn every_task_draws_something_in_its_frame() {
        for task in Task::all_defaults() {
            let start = crate::tasks::Env::new(&task, 0).state();
            let f = frame(&task.sketch(&start), 0, task.max_episode_steps(), 0.0);
            assert!(
                f.contains('@') && f.lines().count() >= 7,
                "{}: {f}",
                task.name()
            );
        }
        // Acrobot hanging down: the links are below the pivot.
        let a = acrobot::Params::default();
        let f = frame(&a.sketch(&[0.0; 4]), 0, None, 0.0);
        let r = rows(&f);
        let pivot_row = r.iter().position(|l| l.contains('@')).unwrap();
        let lowest_link = r.iter().rposition(|l| l.contains('o')).unwrap();
        assert!(lowest_link > pivot_row, "{f}");
        // The mountain car moves right as its position grows.
        let m = mountain_car::Params::default();
        let car = |x: f64| {
            let f = frame(&m.sketch(&[x, 0.0]), 0, None, 0.0);
            f.lines().find_map(|l| l.find('@')).unwrap()
        };
        assert!(car(0.3) > car(-0.9));
    }
}
