//! Nets generated from a description rather than read from a file.

use crate::model::{ModelError, Net, NetBuilder};

/// The Kanban system of Ciardo & Tilgner (1996), with `n` cards per cell:
/// four cells with places `free_i` (initially `n`), `m_i`, `b_i`, `d_i`, all
/// transitions single-server.
pub fn kanban(n: u32) -> Result<Net, ModelError> {
    let mut b = NetBuilder::new(format!("kanban{n}"));
    let redo = [0.36, 0.42, 0.39, 0.33];
    let ok = [0.84, 0.98, 0.91, 0.77];
    let mut free = [0; 4];
    let mut m = [0; 4];
    let mut bb = [0; 4];
    let mut d = [0; 4];
    for i in 0..4 {
        free[i] = b.place(format!("free{}", i + 1), n);
        m[i] = b.place(format!("m{}", i + 1), 0);
        bb[i] = b.place(format!("b{}", i + 1), 0);
        d[i] = b.place(format!("d{}", i + 1), 0);
    }
    let t = b.timed("in", 1.0);
    b.input(t, free[0], 1).output(t, m[0], 1);
    for i in 0..4 {
        let c = i + 1;
        let t = b.timed(format!("redo{c}"), redo[i]);
        b.input(t, m[i], 1).output(t, bb[i], 1);
        let t = b.timed(format!("ok{c}"), ok[i]);
        b.input(t, m[i], 1).output(t, d[i], 1);
        let t = b.timed(format!("back{c}"), 0.3);
        b.input(t, bb[i], 1).output(t, m[i], 1);
    }
    let t = b.timed("s1", 0.4);
    b.input(t, d[0], 1)
        .input(t, free[1], 1)
        .input(t, free[2], 1);
    b.output(t, free[0], 1)
        .output(t, m[1], 1)
        .output(t, m[2], 1);
    let t = b.timed("s2", 0.5);
    b.input(t, d[1], 1).input(t, d[2], 1).input(t, free[3], 1);
    b.output(t, free[1], 1)
        .output(t, free[2], 1)
        .output(t, m[3], 1);
    let t = b.timed("out4", 0.9);
    b.input(t, d[3], 1).output(t, free[3], 1);
    b.build()
}
