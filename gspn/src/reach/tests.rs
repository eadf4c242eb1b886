//! The explorer's tests, from when it was one file.

use super::*;
use crate::model::NetBuilder;

/// Every field starts one bit wide (or as wide as its initial marking or
/// capacity) and widens as tokens grow.
const NARROW: Sizing = Sizing {
    walk_steps: 0,
    semiflows: false,
};

#[test]
fn layout_round_trips_markings() {
    let l = Layout::new(vec![3, 40, 30, 1]);
    assert_eq!(l.words(), 2);
    let m = [5, 1 << 30, 12345, 1];
    let mut k = vec![0; 2];
    l.encode(&m, &mut k);
    let mut back = [0; 4];
    l.decode(&k, &mut back);
    assert_eq!(back, m);
}

/// One token that any of `n` transitions moves to `done`: two
/// markings, and `n` edges out of the first, in transition order.
fn fan(n: usize) -> ReachabilityGraph {
    let mut b = NetBuilder::new("fan");
    let start = b.place("start", 1);
    let done = b.place("done", 0);
    for i in 0..n {
        let t = b.timed(format!("t{i}"), 1.0);
        b.input(t, start, 1).output(t, done, 1);
    }
    let rg = explore(&b.build().unwrap(), ExploreOptions::default()).unwrap();
    assert_eq!(rg.len(), 2);
    let out: Vec<Edge> = rg.out(0).collect();
    assert_eq!(out.len(), n);
    assert!(out
        .iter()
        .enumerate()
        .all(|(i, e)| e.transition == i as u32 && e.target == 1));
    rg
}

#[test]
fn state_tables_grow_fourfold_past_a_quarter_full_while_small_and_half_full_when_big() {
    // Small tables hold a quarter of their slots.
    assert_eq!(grown_capacity(1024, 256), 1024);
    assert_eq!(grown_capacity(1024, 257), 4096);
    assert_eq!(grown_capacity(1024, 1024), 4096);
    // Far past the load: fourfold steps until the states fit.
    assert_eq!(grown_capacity(1024, 1025), 16384);
    assert_eq!(grown_capacity(1 << 13, 58_400), 1 << 19);
    // The biggest sparse table holds a quarter too, the next half.
    assert_eq!(grown_capacity(SPARSE_SLOTS, SPARSE_SLOTS / 4), SPARSE_SLOTS);
    assert_eq!(
        grown_capacity(SPARSE_SLOTS, SPARSE_SLOTS / 4 + 1),
        SPARSE_SLOTS * 4
    );
    assert_eq!(
        grown_capacity(SPARSE_SLOTS / 4, 2 * SPARSE_SLOTS),
        SPARSE_SLOTS * 4
    );
    assert_eq!(
        grown_capacity(SPARSE_SLOTS * 4, 2 * SPARSE_SLOTS + 1),
        SPARSE_SLOTS * 16
    );
}

#[test]
fn growing_arrays_double_until_a_mebibyte_then_jump_to_a_mapped_capacity() {
    let mut v: Vec<u32> = Vec::new();
    make_room(&mut v, 1000);
    assert!(v.capacity() >= 1000 && v.capacity() < 4096);
    v.resize(v.capacity(), 7);
    let before = v.capacity();
    make_room(&mut v, 1);
    assert_eq!(v.capacity(), before * 2);
    v.resize((SMALL_BYTES / 4) - 10, 7);
    make_room(&mut v, 100);
    assert_eq!(v.capacity(), MAPPED_BYTES / 4);
    assert!(v.iter().all(|&x| x == 7));
}

#[test]
fn edge_offsets_past_32_bits_switch_to_64_keeping_the_earlier_ones() {
    let mut o = EdgeOffsets::new();
    o.push(7);
    o.push(u32::MAX as usize);
    assert!(matches!(o, EdgeOffsets::Narrow(_)));
    let big = u32::MAX as usize + 3;
    o.push(big);
    o.push(big + 10);
    assert!(matches!(o, EdgeOffsets::Wide(_)));
    let all: Vec<usize> = (0..o.len()).map(|i| o.get(i)).collect();
    assert_eq!(all, [0, 7, u32::MAX as usize, big, big + 10]);
    assert_eq!(o.state_of_edge(big + 1), 3);
    assert_eq!(o.state_of_edge(6), 0);
    assert_eq!(o.bytes(), 5 * 8);
}

#[test]
fn edges_keep_their_transitions_at_every_label_width() {
    // 256 and 65 536 transitions are the most each narrower form holds.
    for (n, form) in [
        (256, "packed"),
        (257, "two bytes"),
        (65_536, "two bytes"),
        (70_000, "four bytes"),
    ] {
        let got = match fan(n).edges {
            Edges::Packed(_) => "packed",
            Edges::Split {
                labels: EdgeLabels::Byte(_),
                ..
            } => "one byte",
            Edges::Split {
                labels: EdgeLabels::Narrow(_),
                ..
            } => "two bytes",
            Edges::Split {
                labels: EdgeLabels::Wide(_),
                ..
            } => "four bytes",
        };
        assert_eq!(got, form, "{n} transitions");
    }
}

#[test]
fn packed_edges_split_when_a_target_reaches_2_to_the_24_keeping_the_earlier_ones() {
    let mut e = ByteEdges::default();
    e.make_room(4);
    e.push(5, 255);
    e.push(PACKED_STATES - 1, 0);
    assert!(e.labels.is_none());
    assert_eq!(e.bytes(), 8);
    e.push(PACKED_STATES, 7);
    e.make_room(1);
    e.push(3, 2);
    assert_eq!(e.bytes(), 4 * 5);
    let edges = e.finish();
    assert!(matches!(
        edges,
        Edges::Split {
            labels: EdgeLabels::Byte(_),
            ..
        }
    ));
    let all: Vec<(u32, u32)> = (0..edges.len())
        .map(|k| (edges.get(k).target, edges.get(k).transition))
        .collect();
    assert_eq!(
        all,
        [(5, 255), (PACKED_STATES - 1, 0), (PACKED_STATES, 7), (3, 2)]
    );
}

#[test]
fn semiflow_bounds_give_kanban_fields_their_final_width_from_the_start() {
    // Every Kanban place is bounded by N through its cell's semiflow:
    // 3 bits for N = 4 or 5, with nothing left to widen, and no walk.
    for n in [4, 5] {
        let net = crate::models::kanban(n).unwrap();
        let bounds = crate::invariants::place_bounds(&net, SEMIFLOW_ROWS);
        assert!(bounds.iter().all(|b| *b == Some(u64::from(n))));
    }
    let net = crate::models::kanban(4).unwrap();
    let rg = explore_sized(
        &net,
        ExploreOptions::default(),
        Sizing {
            walk_steps: 0,
            semiflows: true,
        },
    )
    .unwrap();
    assert_eq!(rg.store.layout.width, vec![3; 16]);
    assert_eq!(rg.widenings, 0);
    let narrow = explore_sized(&net, ExploreOptions::default(), NARROW).unwrap();
    assert!(narrow.widenings > 0, "without the bounds the fields widen");
    assert_same_graph(&rg, &narrow);
}

#[test]
fn fields_widen_when_tokens_grow() {
    // A producer bounded at 100 by an inhibitor: the field starts 1 bit wide.
    let mut b = NetBuilder::new("grow");
    let p = b.place("p", 0);
    let t = b.timed("t", 1.0);
    b.output(t, p, 1).inhibitor(t, p, 100);
    let net = b.build().unwrap();
    let rg = explore_sized(&net, ExploreOptions::default(), NARROW).unwrap();
    assert_eq!(rg.len(), 101);
    assert!(rg.widenings > 0);
    assert_eq!(rg.store.get(100), vec![100]);
    assert_eq!(rg.dead(), vec![100]);
}

#[test]
fn widening_never_spends_a_word_on_room_the_markings_do_not_need() {
    // Kanban N=4 needs 3 bits in each of 16 places: exactly one word
    // with the guards. A short walk sees some places at 2 or 3 tokens
    // only, and the room a later widening adds would push the layout
    // to two words; the fields must be re-fitted tightly instead.
    let net = crate::models::kanban(4).unwrap();
    let reference = explore(&net, ExploreOptions::default()).unwrap();
    for walk_steps in [0, 5, 20, 60, 200] {
        let sizing = Sizing {
            walk_steps,
            semiflows: false,
        };
        let rg = explore_sized(&net, ExploreOptions::default(), sizing).unwrap();
        assert_eq!(rg.store.layout.words(), 1, "walk of {walk_steps}");
        assert_eq!(rg.len(), 454_475);
        assert_eq!(rg.edges, reference.edges, "walk of {walk_steps}");
    }
}

#[test]
fn the_sizing_walk_sees_the_counts_breadth_first_search_reaches_last() {
    // Nine tokens move one at a time from p to q: q holds 9 only at
    // the end, where BFS would have widened its field twice.
    let mut b = NetBuilder::new("drain");
    let p = b.place("p", 9);
    let q = b.place("q", 0);
    let t = b.timed("t", 1.0);
    b.input(t, p, 1);
    b.output(t, q, 1);
    let net = b.build().unwrap();
    let rule = FiringRule::new(&net);
    assert_eq!(tokens_seen_on_a_walk(&net, &rule, 100), vec![9, 9]);
}

#[test]
fn the_sizing_walk_stops_short_of_overflow_on_an_unbounded_place() {
    let mut b = NetBuilder::new("pump");
    let p = b.place("p", 0);
    let t = b.timed("t", 1.0);
    b.output(t, p, 1 << 19);
    let net = b.build().unwrap();
    let rule = FiringRule::new(&net);
    let seen = tokens_seen_on_a_walk(&net, &rule, 1000);
    assert!(seen[0] <= WALK_CEILING, "{seen:?}");
}

#[test]
fn widening_moves_on_and_an_unbounded_net_reaches_max_states() {
    // One source feeding A, B and C: every successor outgrows all three
    // fields at once. Widening one field with room once cost a word, the
    // tight re-fit then shrank another, and the same state overflowed
    // again for ever, whatever --max-states said.
    let mut b = NetBuilder::new("abc");
    let t = b.timed("src", 1.0);
    for name in ["A", "B", "C"] {
        let p = b.place(name, 0);
        b.output(t, p, 1);
    }
    let net = b.build().unwrap();
    for sizing in [SIZING, NARROW] {
        for limit in [8192, 100_000, 3_000_000] {
            let err = explore_sized(
                &net,
                ExploreOptions {
                    max_states: limit,
                    ..ExploreOptions::default()
                },
                sizing,
            )
            .unwrap_err();
            assert!(
                matches!(err, ReachError::TooManyStates { limit: l, .. } if l == limit),
                "{err}"
            );
        }
    }
}

/// Thirty places fed by sources: one transition feeding them all
/// (`shared`), or one transition each.
fn thirty_sources(shared: bool) -> Net {
    let mut b = NetBuilder::new("thirty");
    let one = b.timed("src", 1.0);
    for i in 0..30 {
        let p = b.place(format!("p{i}"), 0);
        let t = if shared || i == 0 {
            one
        } else {
            b.timed(format!("src{i}"), 1.0)
        };
        b.output(t, p, 1);
    }
    b.build().unwrap()
}

#[test]
fn thirty_source_fed_places_stop_at_a_small_memory_budget_within_seconds() {
    // With the default --max-states these once grew to 3.6 GB and
    // aborted under a 4 GB cap.
    let budget = 64 << 20;
    for shared in [true, false] {
        let t0 = std::time::Instant::now();
        let opts = ExploreOptions {
            max_bytes: Some(budget),
            ..ExploreOptions::default()
        };
        let err = explore(&thirty_sources(shared), opts).unwrap_err();
        let ReachError::TooMuchMemory { limit, states, .. } = &err else {
            panic!("{err:?}");
        };
        assert_eq!(*limit, budget);
        assert!(*states > 1000, "{err}");
        assert!(err
            .to_string()
            .contains("exceeds --max-memory 67108864 bytes"));
        let secs = t0.elapsed().as_secs_f64();
        assert!(secs < 10.0, "shared {shared}: {secs} s");
    }
}

#[test]
fn a_budget_the_graph_fits_in_changes_nothing() {
    let net = crate::models::kanban(2).unwrap();
    let free = explore(&net, ExploreOptions::default()).unwrap();
    let opts = ExploreOptions {
        max_bytes: Some(free.peak_bytes * 8 + (64 << 20)),
        ..ExploreOptions::default()
    };
    assert_same_graph(&free, &explore(&net, opts).unwrap());
    // And one it does not fit in stops it, on the general path too.
    for sizing in [SIZING, NARROW] {
        let tight = ExploreOptions {
            max_bytes: Some(1 << 16),
            ..ExploreOptions::default()
        };
        let err = explore_sized(&net, tight, sizing).unwrap_err();
        assert!(matches!(err, ReachError::TooMuchMemory { .. }), "{err}");
    }
}

#[test]
fn a_long_chain_of_vanishing_markings_explores_in_linear_time() {
    // buf (2) and idle (1) feed `start` (priority 2) once; then `skip`
    // (priority 1, no inputs) counts `done` up for ever. The markings
    // differ only in their last field, which the fast hash spread over
    // a sixteenth of a big table's homes: 320 000 markings took 15 s.
    let mut b = NetBuilder::new("chain");
    let buf = b.place("buf", 2);
    let busy = b.place("busy", 0);
    let idle = b.place("idle", 1);
    let done = b.place("done", 0);
    let imm = |priority| Timing::Immediate {
        weight: 1.0,
        priority,
    };
    let start = b.transition("start", imm(2));
    b.input(start, buf, 2)
        .input(start, idle, 1)
        .output(start, busy, 1);
    let skip = b.transition("skip", imm(1));
    b.output(skip, done, 1);
    let net = b.build().unwrap();
    let t0 = std::time::Instant::now();
    let limit = 140_000;
    let err = explore(
        &net,
        ExploreOptions {
            max_states: limit,
            ..ExploreOptions::default()
        },
    )
    .unwrap_err();
    assert!(matches!(err, ReachError::TooManyStates { .. }), "{err}");
    let secs = t0.elapsed().as_secs_f64();
    assert!(secs < 10.0, "{limit} markings took {secs} s");
}

#[test]
fn unbounded_net_hits_max_states_with_clear_error() {
    let mut b = NetBuilder::new("unbounded");
    let p = b.place("p", 0);
    let t = b.timed("t", 1.0);
    b.output(t, p, 1);
    let net = b.build().unwrap();
    let err = explore(
        &net,
        ExploreOptions {
            max_states: 1000,
            ..ExploreOptions::default()
        },
    )
    .unwrap_err();
    assert!(matches!(err, ReachError::TooManyStates { limit: 1000, .. }));
}

#[test]
fn bounded_net_beyond_max_states_names_a_marking_it_reached() {
    // Kanban N=3 fits one word, so this stops inside the fast path.
    let net = crate::models::kanban(3).unwrap();
    let err = explore(
        &net,
        ExploreOptions {
            max_states: 5000,
            ..ExploreOptions::default()
        },
    )
    .unwrap_err();
    let ReachError::TooManyStates { limit, marking } = err else {
        panic!("{err:?}");
    };
    assert_eq!(limit, 5000);
    let full = explore(&net, ExploreOptions::default()).unwrap();
    let reached: Vec<String> = (0..full.len())
        .map(|i| format_marking(&net, &full.store.get(i)))
        .collect();
    assert!(reached.contains(&marking), "{marking}");
}

#[test]
fn every_bit_of_a_marking_reaches_the_slot_index() {
    // Flipping any one bit must move the slot (the low bits of the
    // hash) nearly always; a mix that drops high bits never does.
    let mask = (1u64 << 20) - 1;
    let mut x = 0x1234_5678_9ABC_DEF0u64;
    for bit in 0..64 {
        let mut moved = 0;
        for _ in 0..200 {
            x = x.rotate_left(7).wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x9E37;
            let a = hash_key(&[x]) & mask;
            let b = hash_key(&[x ^ (1 << bit)]) & mask;
            moved += usize::from(a != b);
        }
        assert!(
            moved >= 195,
            "bit {bit} moved the slot {moved} times in 200"
        );
    }
}

#[test]
fn capacity_disables_transitions() {
    let mut b = NetBuilder::new("cap");
    let p = b.place("p", 0);
    let t = b.timed("t", 1.0);
    b.output(t, p, 1);
    let mut net = b.build().unwrap();
    net.places[p].capacity = Some(3);
    let rg = explore(&net, ExploreOptions::default()).unwrap();
    assert_eq!(rg.len(), 4);
}

#[test]
fn arc_heavier_than_capacity_never_fires() {
    let mut b = NetBuilder::new("cap2");
    let p = b.place("p", 0);
    let t = b.timed("t", 1.0);
    b.output(t, p, 3);
    let mut net = b.build().unwrap();
    net.places[p].capacity = Some(2);
    let rg = explore(&net, ExploreOptions::default()).unwrap();
    assert_eq!(rg.len(), 1);
    assert_eq!(rg.dead(), vec![0]);
}

/// The markings of `net` by a plain search on unpacked markings, sorted.
fn plain_search(net: &Net) -> Vec<Vec<u32>> {
    let rule = FiringRule::new(net);
    let mut seen = vec![net.initial_marking()];
    let mut k = 0;
    let mut firable = Vec::new();
    while k < seen.len() {
        let m = seen[k].clone();
        rule.firable(&m, &mut firable);
        for &t in &firable {
            let mut n = m.clone();
            rule.fire(net, t, &mut n).unwrap();
            if !seen.contains(&n) {
                seen.push(n);
            }
        }
        k += 1;
    }
    seen.sort();
    seen
}

/// The markings exploration finds, sorted. Explored twice, with fields
/// sized by the walk and with every field starting narrow (so that it
/// widens as tokens grow), and both must give the same graph.
fn packed_search(net: &Net) -> Vec<Vec<u32>> {
    let rg = explore(net, ExploreOptions::default()).unwrap();
    let narrow = explore_sized(net, ExploreOptions::default(), NARROW).unwrap();
    assert_same_graph(&rg, &narrow);
    let mut got: Vec<Vec<u32>> = (0..rg.len()).map(|i| rg.store.get(i)).collect();
    got.sort();
    got
}

fn assert_same_graph(a: &ReachabilityGraph, b: &ReachabilityGraph) {
    assert_eq!(a.len(), b.len());
    for i in 0..a.len() {
        assert_eq!(a.store.get(i), b.store.get(i), "marking {i}");
        assert!(a.out(i).eq(b.out(i)), "edges of {i}");
    }
    assert_eq!(a.vanishing, b.vanishing);
}

#[test]
fn sizing_the_fields_first_changes_the_encoding_not_the_graph() {
    // Kanban widens every non-initial place, and FMS-like growth is
    // covered by the nets of the other tests through packed_search.
    for n in 1..=2 {
        let net = crate::models::kanban(n).unwrap();
        let sized = explore(&net, ExploreOptions::default()).unwrap();
        let narrow = explore_sized(&net, ExploreOptions::default(), NARROW).unwrap();
        assert_same_graph(&sized, &narrow);
    }
}

#[test]
fn markings_wider_than_a_word_are_told_apart() {
    // Three places of 2^25 tokens need 78 bits: two words per marking, so
    // the table compares hashed tags and then the stored markings.
    let big = 1 << 25;
    let mut b = NetBuilder::new("wide");
    let x = b.place("x", big);
    let y = b.place("y", big);
    let z = b.place("z", big);
    let t = b.timed("t", 1.0);
    b.input(t, x, 1).output(t, y, 1).inhibitor(t, y, big + 3);
    let u = b.timed("u", 1.0);
    b.input(u, y, 1).output(u, z, 1).inhibitor(u, z, big + 2);
    let net = b.build().unwrap();
    let rg = explore(&net, ExploreOptions::default()).unwrap();
    assert_eq!(rg.store.layout.words(), 2);
    assert_eq!(packed_search(&net), plain_search(&net));
}

#[test]
fn one_word_markings_too_dense_for_eight_byte_slots_keep_tagged_slots() {
    // Two places bounded by 2^29 need 30 bits each: 60 bits of counts
    // leave a compact slot too few bits for its displacement, so these
    // one-word markings go in sixteen-byte slots.
    let big = 1 << 28;
    let mut b = NetBuilder::new("dense");
    let x = b.place("x", big);
    let y = b.place("y", big);
    let t = b.timed("t", 1.0);
    b.input(t, x, 1).output(t, y, 1).inhibitor(t, y, big + 3);
    let net = b.build().unwrap();
    let rg = explore(&net, ExploreOptions::default()).unwrap();
    assert_eq!(rg.store.layout.words(), 1);
    assert!(compact::Coding::new(&rg.store.layout).is_none());
    assert!(matches!(
        Table::for_store(&rg.store, 1024),
        Table::Tagged(_)
    ));
    assert_eq!(rg.len(), 4);
    assert_eq!(packed_search(&net), plain_search(&net));
}

#[test]
fn four_tests_at_a_time_find_the_transitions_one_at_a_time_finds() {
    // Kanban's 16 timed transitions make one run long enough for the
    // AVX2 path; every reachable marking, and each with one token
    // moved, must give the same enabled set both ways.
    let net = crate::models::kanban(2).unwrap();
    let rg = explore(&net, ExploreOptions::default()).unwrap();
    let layout = &rg.store.layout;
    let mut rule = FiringRule::new(&net);
    rule.pack_deltas(&net, layout);
    let (one, wide) = (&rule.one_word, &rule.one_word_wide);
    assert!(one.len() >= WIDE_RUN);
    if !has_avx2() {
        assert!(wide.pos.is_empty());
        return;
    }
    for i in 0..rg.len() {
        let key = rg.store.key(i)[0];
        for x in [key, key ^ 1, key.wrapping_add(1 << layout.shift[3])] {
            let x = x | layout.guards[0];
            let one_at_a_time = one
                .iter()
                .enumerate()
                .fold(0u64, |set, (k, o)| set | u64::from(o.enabled(x)) << k);
            assert_eq!(enabled_wide(wide, 0, one.len(), x), Some(one_at_a_time));
        }
    }
    // A short run stays inline.
    assert_eq!(enabled_wide(wide, 0, WIDE_RUN - 1, 0), None);
}

#[test]
fn compact_slots_keep_kanban_probes_short() {
    // Near the highest load a table allows, ½, linear probing averages
    // well under one slot past home; a mix that left bits of the code
    // out of the slot index (as one once did) makes runs of several
    // slots.
    let rg = explore(
        &crate::models::kanban(3).unwrap(),
        ExploreOptions::default(),
    )
    .unwrap();
    let coding = compact::Coding::new(&rg.store.layout).expect("Kanban fits compact slots");
    // 58 400 markings in 2^17 slots: load 0.45.
    let mut t = CompactTable::new(coding.clone(), 1 << 17).unwrap();
    for id in 0..rg.store.len() {
        match t.probe(coding.hash(coding.code(rg.store.key(id)[0]))) {
            Probe::Vacant(at) => t.insert(at, id as u32),
            other => panic!("marking {id} is new but the probe says {other:?}"),
        }
    }
    let d = t.mean_displacement();
    assert!(d < 0.5, "mean displacement {d}");
}

#[test]
fn big_rises_widen_a_field_without_touching_its_neighbours() {
    // `pump` adds 5 tokens to a 1-bit field at a time, up to 20; `a` and
    // `b` sit on either side of it in the packed word.
    let mut b = NetBuilder::new("rises");
    let a = b.place("a", 1);
    let p = b.place("p", 0);
    let c = b.place("b", 1);
    let pump = b.timed("pump", 1.0);
    b.output(pump, p, 5).inhibitor(pump, p, 20);
    let drain = b.timed("drain", 1.0);
    b.input(drain, p, 3).input(drain, a, 1).output(drain, c, 1);
    let back = b.timed("back", 1.0);
    b.input(back, c, 2).output(back, a, 2);
    let net = b.build().unwrap();
    let got = packed_search(&net);
    assert_eq!(got, plain_search(&net));
    assert!(got.iter().any(|m| m[1] >= 20));
}

#[test]
fn inhibitor_and_capacity_on_one_place_both_hold() {
    // t fills p up to its capacity 6 unless p holds 4 or more (the
    // inhibitor is the tighter bound); u empties it two at a time.
    let mut b = NetBuilder::new("bounds");
    let p = b.place("p", 0);
    let t = b.timed("t", 1.0);
    b.output(t, p, 3).inhibitor(t, p, 4);
    let u = b.timed("u", 1.0);
    b.input(u, p, 2);
    let mut net = b.build().unwrap();
    net.places[p].capacity = Some(6);
    let got = packed_search(&net);
    assert_eq!(got, plain_search(&net));
    let counts: Vec<u32> = got.iter().map(|m| m[0]).collect();
    assert_eq!(counts, vec![0, 1, 2, 3, 4, 5, 6]);
}

#[test]
fn only_top_priority_immediates_fire() {
    let mut b = NetBuilder::new("prio");
    let p = b.place("p", 1);
    let a = b.place("a", 0);
    let c = b.place("c", 0);
    let hi = b.transition(
        "hi",
        Timing::Immediate {
            weight: 1.0,
            priority: 2,
        },
    );
    let lo = b.transition(
        "lo",
        Timing::Immediate {
            weight: 1.0,
            priority: 1,
        },
    );
    b.input(hi, p, 1).output(hi, a, 1);
    b.input(lo, p, 1).output(lo, c, 1);
    let net = b.build().unwrap();
    let rg = explore(&net, ExploreOptions::default()).unwrap();
    assert_eq!(rg.len(), 2);
    assert!(rg.vanishing[0]);
    assert_eq!(rg.store.get(1), vec![0, 1, 0]);
}
