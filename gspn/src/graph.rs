//! Strongly connected components, used twice: on the vanishing subgraph (to
//! find vanishing loops and timeless traps) and on the CTMC (to find the
//! recurrent classes of a reducible chain).

/// Strongly connected components of a graph on `0..n`.
#[derive(Debug, Clone)]
pub struct Sccs {
    /// Component of each vertex.
    pub component: Vec<u32>,
    /// Components in the order Tarjan's algorithm completes them: every
    /// component comes after all components reachable from it.
    pub members: Vec<Vec<u32>>,
}

/// Tarjan's algorithm without recursion. `succ(v, out)` fills `out` with the
/// successors of `v`.
pub fn tarjan(n: usize, mut succ: impl FnMut(u32, &mut Vec<u32>)) -> Sccs {
    const UNSEEN: u32 = u32::MAX;
    let mut index = vec![UNSEEN; n];
    let mut low = vec![0u32; n];
    let mut on_stack = vec![false; n];
    let mut component = vec![UNSEEN; n];
    let mut stack: Vec<u32> = Vec::new();
    let mut members = Vec::new();
    // Call stack frames: (vertex, successors, next successor position).
    let mut frames: Vec<(u32, Vec<u32>, usize)> = Vec::new();
    let mut spare: Vec<Vec<u32>> = Vec::new();
    let mut next = 0u32;
    for root in 0..n as u32 {
        if index[root as usize] != UNSEEN {
            continue;
        }
        let mut buf = spare.pop().unwrap_or_default();
        buf.clear();
        succ(root, &mut buf);
        index[root as usize] = next;
        low[root as usize] = next;
        next += 1;
        stack.push(root);
        on_stack[root as usize] = true;
        frames.push((root, buf, 0));
        while let Some(frame) = frames.last_mut() {
            let v = frame.0;
            if frame.2 < frame.1.len() {
                let w = frame.1[frame.2];
                frame.2 += 1;
                if index[w as usize] == UNSEEN {
                    let mut buf = spare.pop().unwrap_or_default();
                    buf.clear();
                    succ(w, &mut buf);
                    index[w as usize] = next;
                    low[w as usize] = next;
                    next += 1;
                    stack.push(w);
                    on_stack[w as usize] = true;
                    frames.push((w, buf, 0));
                } else if on_stack[w as usize] {
                    low[v as usize] = low[v as usize].min(index[w as usize]);
                }
                continue;
            }
            let (v, buf, _) = frames.pop().unwrap_or_default();
            spare.push(buf);
            if let Some(parent) = frames.last() {
                let p = parent.0 as usize;
                low[p] = low[p].min(low[v as usize]);
            }
            if low[v as usize] == index[v as usize] {
                let id = members.len() as u32;
                let mut comp = Vec::new();
                while let Some(w) = stack.pop() {
                    on_stack[w as usize] = false;
                    component[w as usize] = id;
                    comp.push(w);
                    if w == v {
                        break;
                    }
                }
                members.push(comp);
            }
        }
    }
    Sccs { component, members }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_come_after_what_they_reach() {
        // 0 -> 1 <-> 2 -> 3, 3 -> 3
        let adj: Vec<Vec<u32>> = vec![vec![1], vec![2], vec![1, 3], vec![3]];
        let s = tarjan(4, |v, out| out.extend(&adj[v as usize]));
        assert_eq!(s.members.len(), 3);
        assert_eq!(s.component[1], s.component[2]);
        assert!(s.component[3] < s.component[1]);
        assert!(s.component[1] < s.component[0]);
    }

    #[test]
    fn deep_chains_do_not_overflow_the_stack() {
        let n = 200_000;
        let s = tarjan(n, |v, out| {
            if (v as usize) + 1 < n {
                out.push(v + 1)
            }
        });
        assert_eq!(s.members.len(), n);
    }
}
