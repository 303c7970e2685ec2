//! The cart-pole drawn in text, for animating an episode in a terminal.
//!
//! A frame is a grid of characters: the pole as a line of `o` from the cart's pivot, the cart as
//! `[___]` on a track of `=`, the track's bounds as `|`, and a status line with the step count.
//! Terminal cells are about twice as tall as they are wide, so a column is half a row's height.

use crate::env::{Params, State};

/// Columns of a frame.
pub const WIDTH: usize = 72;
/// Rows above the track (the pole's full length is drawn in these).
pub const POLE_ROWS: usize = 9;

/// The frame of `state` after `step` steps, without terminal control codes.
pub fn frame(params: &Params, state: &State, step: u32, push: f64) -> String {
    let [x, _, theta, _] = *state;
    let half_track = params.x_threshold * 1.1;
    let col = |metres: f64| {
        let c = (metres + half_track) / (2.0 * half_track) * (WIDTH - 1) as f64;
        c.round().clamp(0.0, (WIDTH - 1) as f64) as usize
    };
    let cart = col(x);
    let mut grid = vec![vec![' '; WIDTH]; POLE_ROWS + 2];
    // The pole: POLE_ROWS rows tall when upright; a row is two columns high.
    let rows = POLE_ROWS as f64 - 0.5;
    let points = 4 * POLE_ROWS;
    for k in 1..=points {
        let along = k as f64 / points as f64 * rows;
        let r = (along * theta.cos()).round() as i64;
        let c = cart as i64 + (2.0 * along * theta.sin()).round() as i64;
        if (1..=POLE_ROWS as i64).contains(&r) && (0..WIDTH as i64).contains(&c) {
            grid[POLE_ROWS - r as usize][c as usize] = 'o';
        }
    }
    // The cart and the track.
    let cart_row = POLE_ROWS;
    for (i, ch) in "[___]".chars().enumerate() {
        let c = cart as i64 + i as i64 - 2;
        if (0..WIDTH as i64).contains(&c) {
            grid[cart_row][c as usize] = ch;
        }
    }
    if push != 0.0 {
        let (c, arrow) = if push > 0.0 {
            (cart as i64 - 5, ">>")
        } else {
            (cart as i64 + 4, "<<")
        };
        for (i, ch) in arrow.chars().enumerate() {
            let c = c + i as i64;
            if (0..WIDTH as i64).contains(&c) {
                grid[cart_row][c as usize] = ch;
            }
        }
    }
    let track = &mut grid[POLE_ROWS + 1];
    track.fill('=');
    for bound in [-params.x_threshold, params.x_threshold] {
        track[col(bound)] = '|';
    }
    let mut out: String = grid
        .iter()
        .map(|row| row.iter().collect::<String>().trim_end().to_string() + "\n")
        .collect();
    let limit = params
        .max_episode_steps
        .map_or(String::new(), |l| format!("/{l}"));
    out.push_str(&format!(
        "step {step}{limit}   x {x:+.3} m   theta {:+.2} deg\n",
        theta.to_degrees()
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(s: &str) -> Vec<&str> {
        s.lines().collect()
    }

    /// The column of the pole's tip: the 'o' in the highest row that has one.
    fn tip(rows: &[&str]) -> usize {
        rows.iter().find_map(|r| r.find('o')).unwrap()
    }

    #[test]
    fn an_upright_pole_stands_over_the_cart_in_the_middle() {
        let f = frame(&Params::default(), &[0.0; 4], 7, 0.0);
        let r = rows(&f);
        assert_eq!(r.len(), POLE_ROWS + 3);
        let cart = r[POLE_ROWS].find("[___]").unwrap() + 2;
        assert_eq!(cart, (WIDTH - 1).div_ceil(2));
        for row in &r[..POLE_ROWS] {
            assert_eq!(row.find('o'), Some(cart), "{f}");
        }
        assert_eq!(r[POLE_ROWS + 1].matches('|').count(), 2);
        assert!(r[POLE_ROWS + 2].starts_with("step 7/500"));
    }

    #[test]
    fn the_pole_leans_the_way_theta_says_and_the_cart_moves_with_x() {
        let right = frame(&Params::default(), &[1.0, 0.0, 0.2, 0.0], 0, 0.0);
        let r = rows(&right);
        let cart = r[POLE_ROWS].find("[___]").unwrap() + 2;
        assert!(cart > WIDTH / 2 + 10);
        assert!(tip(&r) > cart + 2, "positive theta leans right:\n{right}");
        let left = frame(&Params::default(), &[0.0, 0.0, -0.2, 0.0], 0, -10.0);
        let l = rows(&left);
        assert!(tip(&l) + 2 < WIDTH / 2, "{left}");
        assert!(l[POLE_ROWS].contains("<<"), "a push to the left is shown");
    }
}
