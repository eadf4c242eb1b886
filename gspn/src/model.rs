//! The GSPN model: places, timed and immediate transitions, and arcs.
//!
//! A [`Net`] is plain data that any file format can produce. [`Net::validate`]
//! is the single gate every reader passes through, so a bad model is reported
//! the same way whichever format it came from.

use std::collections::HashSet;

use thiserror::Error;

/// The most tokens a place may hold. Exploration packs a place's count in
/// at most 31 bits, and every reader and the token game hold to the same
/// limit, so that a net either analyses or is refused the same way
/// whichever command reads it.
pub const MAX_TOKENS: u32 = (1 << 31) - 1;

/// A place: a name, an initial marking, an optional capacity.
#[derive(Debug, Clone, PartialEq)]
pub struct Place {
    /// Unique name.
    pub name: String,
    /// Tokens in the initial marking.
    pub initial: u32,
    /// Largest number of tokens the place may hold. A transition whose firing
    /// would exceed it is disabled.
    pub capacity: Option<u32>,
    /// Free text, for reports and diagrams.
    pub description: Option<String>,
}

/// How many firings of a timed transition may proceed in parallel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Servers {
    /// One server: the rate does not depend on the enabling degree.
    Single,
    /// `k` servers: the rate is multiplied by `min(k, enabling degree)`.
    K(u32),
    /// The rate is multiplied by the enabling degree.
    Infinite,
}

/// Whether a transition is timed (exponential) or immediate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Timing {
    /// Fires after an exponentially distributed delay.
    Timed {
        /// Rate of the exponential delay, per server.
        rate: f64,
        /// Server semantics.
        servers: Servers,
    },
    /// Fires in zero time; beats every timed transition.
    Immediate {
        /// Relative probability among the enabled immediates of the top priority.
        weight: f64,
        /// Only the highest enabled priority may fire.
        priority: u32,
    },
}

/// One arc between a place and a transition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Arc {
    /// Index into [`Net::places`].
    pub place: usize,
    /// Tokens moved (input, output) or the inhibiting threshold (inhibitor).
    pub multiplicity: u32,
}

/// A transition with its arcs.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    /// Unique name.
    pub name: String,
    /// Timed or immediate.
    pub timing: Timing,
    /// Input arcs: needs at least `multiplicity` tokens, removes them.
    pub inputs: Vec<Arc>,
    /// Output arcs: adds `multiplicity` tokens.
    pub outputs: Vec<Arc>,
    /// Inhibitor arcs: enabled only while the place holds fewer than
    /// `multiplicity` tokens.
    pub inhibitors: Vec<Arc>,
    /// Free text, for reports and diagrams.
    pub description: Option<String>,
}

/// Which way an arc points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArcKind {
    /// Place to transition, consuming tokens.
    Input,
    /// Transition to place, producing tokens.
    Output,
    /// Place to transition, disabling it at the multiplicity.
    Inhibitor,
}

impl Transition {
    /// Every arc of the transition with its kind: inputs, outputs, inhibitors.
    pub fn arcs(&self) -> impl Iterator<Item = (ArcKind, &Arc)> {
        fn tagged(k: ArcKind, arcs: &[Arc]) -> impl Iterator<Item = (ArcKind, &Arc)> {
            arcs.iter().map(move |a| (k, a))
        }
        tagged(ArcKind::Input, &self.inputs)
            .chain(tagged(ArcKind::Output, &self.outputs))
            .chain(tagged(ArcKind::Inhibitor, &self.inhibitors))
    }

    /// True for immediate transitions.
    pub fn is_immediate(&self) -> bool {
        matches!(self.timing, Timing::Immediate { .. })
    }
}

/// A measure declared in a net file: a name and an expression in the syntax of
/// [`crate::expr`].
#[derive(Debug, Clone, PartialEq)]
pub struct MeasureDecl {
    /// The name reported in results.
    pub name: String,
    /// The expression, for example `P(P1 > 0)`.
    pub expr: String,
    /// Free text.
    pub description: Option<String>,
}

/// A generalized stochastic Petri net.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Net {
    /// Name of the net.
    pub name: String,
    /// Places, in declaration order.
    pub places: Vec<Place>,
    /// Transitions, in declaration order.
    pub transitions: Vec<Transition>,
    /// Named measures that travel with the net.
    pub measures: Vec<MeasureDecl>,
}

/// What is wrong with a model. Every variant names the element.
#[derive(Debug, Error, PartialEq)]
pub enum ModelError {
    /// Two places share a name.
    #[error("duplicate place name `{0}`")]
    DuplicatePlace(String),
    /// Two transitions share a name.
    #[error("duplicate transition name `{0}`")]
    DuplicateTransition(String),
    /// A place and a transition share a name, which makes expressions ambiguous.
    #[error("`{0}` names both a place and a transition")]
    PlaceTransitionClash(String),
    /// Two measures share a name.
    #[error("duplicate measure name `{0}`")]
    DuplicateMeasure(String),
    /// An arc refers to a place that does not exist.
    #[error("transition `{transition}`: arc refers to unknown place `{place}`")]
    UnknownPlace {
        /// The transition.
        transition: String,
        /// The missing place.
        place: String,
    },
    /// An arc refers to a transition that does not exist.
    #[error("arc refers to unknown transition `{0}`")]
    UnknownTransition(String),
    /// A rate that is not a finite positive number.
    #[error("transition `{transition}`: rate must be finite and > 0, got {value}")]
    BadRate {
        /// The transition.
        transition: String,
        /// The offending value.
        value: f64,
    },
    /// A weight that is not a finite positive number.
    #[error("transition `{transition}`: weight must be finite and > 0, got {value}")]
    BadWeight {
        /// The transition.
        transition: String,
        /// The offending value.
        value: f64,
    },
    /// A k-server transition with k = 0.
    #[error("transition `{0}`: a k-server transition needs k >= 1")]
    ZeroServers(String),
    /// An arc with multiplicity 0.
    #[error("transition `{transition}`: arc to place `{place}` has multiplicity 0")]
    ZeroMultiplicity {
        /// The transition.
        transition: String,
        /// The place.
        place: String,
    },
    /// The initial marking exceeds the capacity.
    #[error("place `{place}`: initial marking {initial} exceeds capacity {capacity}")]
    CapacityViolated {
        /// The place.
        place: String,
        /// Its initial marking.
        initial: u32,
        /// Its capacity.
        capacity: u32,
    },
    /// An empty name.
    #[error("an element has an empty name")]
    EmptyName,
    /// An initial marking or a capacity above [`MAX_TOKENS`].
    #[error("place `{place}`: {what} {value} exceeds the limit of 2^31 - 1 tokens")]
    TooManyTokens {
        /// The place.
        place: String,
        /// `initial marking` or `capacity`.
        what: &'static str,
        /// The value.
        value: u32,
    },
    /// An arc multiplicity above [`MAX_TOKENS`].
    #[error("transition `{transition}`: arc to place `{place}` has multiplicity {multiplicity}, above the limit of 2^31 - 1 tokens")]
    ArcTooHeavy {
        /// The transition.
        transition: String,
        /// The place.
        place: String,
        /// The multiplicity.
        multiplicity: u32,
    },
}

impl Net {
    /// Index of the place called `name`.
    pub fn place_index(&self, name: &str) -> Option<usize> {
        self.places.iter().position(|p| p.name == name)
    }

    /// Index of the transition called `name`.
    pub fn transition_index(&self, name: &str) -> Option<usize> {
        self.transitions.iter().position(|t| t.name == name)
    }

    /// The initial marking as a token vector.
    pub fn initial_marking(&self) -> Vec<u32> {
        self.places.iter().map(|p| p.initial).collect()
    }

    /// Checks everything a well-formed GSPN must satisfy.
    pub fn validate(&self) -> Result<(), ModelError> {
        let mut places = HashSet::new();
        for p in &self.places {
            if p.name.is_empty() {
                return Err(ModelError::EmptyName);
            }
            if !places.insert(p.name.as_str()) {
                return Err(ModelError::DuplicatePlace(p.name.clone()));
            }
            check_counts(p)?;
        }
        let mut transitions = HashSet::new();
        for t in &self.transitions {
            if t.name.is_empty() {
                return Err(ModelError::EmptyName);
            }
            if !transitions.insert(t.name.as_str()) {
                return Err(ModelError::DuplicateTransition(t.name.clone()));
            }
            if places.contains(t.name.as_str()) {
                return Err(ModelError::PlaceTransitionClash(t.name.clone()));
            }
            check_timing(t)?;
            self.check_arcs(t)?;
        }
        let mut measures = HashSet::new();
        for m in &self.measures {
            if m.name.is_empty() {
                return Err(ModelError::EmptyName);
            }
            if !measures.insert(m.name.as_str()) {
                return Err(ModelError::DuplicateMeasure(m.name.clone()));
            }
        }
        Ok(())
    }

    /// Every arc of `t` joins a place of the net, with a multiplicity from
    /// 1 to [`MAX_TOKENS`].
    fn check_arcs(&self, t: &Transition) -> Result<(), ModelError> {
        for a in t.inputs.iter().chain(&t.outputs).chain(&t.inhibitors) {
            let Some(place) = self.places.get(a.place) else {
                return Err(ModelError::UnknownPlace {
                    transition: t.name.clone(),
                    place: format!("#{}", a.place),
                });
            };
            if a.multiplicity == 0 {
                return Err(ModelError::ZeroMultiplicity {
                    transition: t.name.clone(),
                    place: place.name.clone(),
                });
            }
            if a.multiplicity > MAX_TOKENS {
                return Err(ModelError::ArcTooHeavy {
                    transition: t.name.clone(),
                    place: place.name.clone(),
                    multiplicity: a.multiplicity,
                });
            }
        }
        Ok(())
    }
}

/// A place's initial marking and capacity are at most [`MAX_TOKENS`], and
/// the marking within the capacity.
fn check_counts(p: &Place) -> Result<(), ModelError> {
    for (what, value) in [
        ("initial marking", Some(p.initial)),
        ("capacity", p.capacity),
    ] {
        if let Some(value) = value.filter(|&v| v > MAX_TOKENS) {
            return Err(ModelError::TooManyTokens {
                place: p.name.clone(),
                what,
                value,
            });
        }
    }
    if let Some(c) = p.capacity {
        if p.initial > c {
            return Err(ModelError::CapacityViolated {
                place: p.name.clone(),
                initial: p.initial,
                capacity: c,
            });
        }
    }
    Ok(())
}

/// A timed transition has a finite positive rate and at least one server;
/// an immediate one a finite positive weight.
fn check_timing(t: &Transition) -> Result<(), ModelError> {
    match t.timing {
        Timing::Timed { rate, servers } => {
            if !(rate.is_finite() && rate > 0.0) {
                return Err(ModelError::BadRate {
                    transition: t.name.clone(),
                    value: rate,
                });
            }
            if servers == Servers::K(0) {
                return Err(ModelError::ZeroServers(t.name.clone()));
            }
        }
        Timing::Immediate { weight, .. } => {
            if !(weight.is_finite() && weight > 0.0) {
                return Err(ModelError::BadWeight {
                    transition: t.name.clone(),
                    value: weight,
                });
            }
        }
    }
    Ok(())
}

/// Builds a [`Net`] by name, resolving arcs as it goes. Used by the readers
/// and by generated models.
#[derive(Debug, Default)]
pub struct NetBuilder {
    net: Net,
}

impl NetBuilder {
    /// An empty net called `name`.
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            net: Net {
                name: name.into(),
                ..Net::default()
            },
        }
    }

    /// Adds a place and returns its index.
    pub fn place(&mut self, name: impl Into<String>, initial: u32) -> usize {
        self.net.places.push(Place {
            name: name.into(),
            initial,
            capacity: None,
            description: None,
        });
        self.net.places.len() - 1
    }

    /// Adds a single-server timed transition.
    pub fn timed(&mut self, name: impl Into<String>, rate: f64) -> usize {
        self.transition(
            name,
            Timing::Timed {
                rate,
                servers: Servers::Single,
            },
        )
    }

    /// Adds a transition with the given timing.
    pub fn transition(&mut self, name: impl Into<String>, timing: Timing) -> usize {
        self.net.transitions.push(Transition {
            name: name.into(),
            timing,
            inputs: Vec::new(),
            outputs: Vec::new(),
            inhibitors: Vec::new(),
            description: None,
        });
        self.net.transitions.len() - 1
    }

    /// Adds an input arc.
    pub fn input(&mut self, transition: usize, place: usize, multiplicity: u32) -> &mut Self {
        self.net.transitions[transition].inputs.push(Arc {
            place,
            multiplicity,
        });
        self
    }

    /// Adds an output arc.
    pub fn output(&mut self, transition: usize, place: usize, multiplicity: u32) -> &mut Self {
        self.net.transitions[transition].outputs.push(Arc {
            place,
            multiplicity,
        });
        self
    }

    /// Adds an inhibitor arc.
    pub fn inhibitor(&mut self, transition: usize, place: usize, multiplicity: u32) -> &mut Self {
        self.net.transitions[transition].inhibitors.push(Arc {
            place,
            multiplicity,
        });
        self
    }

    /// Validates and returns the net.
    pub fn build(self) -> Result<Net, ModelError> {
        self.net.validate()?;
        Ok(self.net)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_place_net() -> NetBuilder {
        let mut b = NetBuilder::new("n");
        let p = b.place("p", 1);
        let q = b.place("q", 0);
        let t = b.timed("t", 1.0);
        b.input(t, p, 1).output(t, q, 1);
        b
    }

    #[test]
    fn valid_net_passes_validation() {
        assert!(two_place_net().build().is_ok());
    }

    #[test]
    fn duplicate_place_is_named() {
        let mut b = two_place_net();
        b.place("p", 0);
        assert_eq!(b.build(), Err(ModelError::DuplicatePlace("p".into())));
    }

    #[test]
    fn non_positive_nan_and_infinite_rates_are_rejected() {
        for rate in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let mut b = two_place_net();
            b.timed("bad", rate);
            let err = b.build().unwrap_err();
            assert!(
                matches!(err, ModelError::BadRate { ref transition, .. } if transition == "bad")
            );
        }
    }

    #[test]
    fn zero_weight_is_rejected() {
        let mut b = two_place_net();
        b.transition(
            "i",
            Timing::Immediate {
                weight: 0.0,
                priority: 1,
            },
        );
        assert!(matches!(b.build(), Err(ModelError::BadWeight { .. })));
    }

    #[test]
    fn initial_marking_above_capacity_is_rejected() {
        let mut b = two_place_net();
        b.net.places[0].capacity = Some(0);
        assert!(matches!(
            b.build(),
            Err(ModelError::CapacityViolated { .. })
        ));
    }

    #[test]
    fn markings_capacities_and_arcs_past_2_to_the_31_are_rejected_naming_the_place() {
        for v in [MAX_TOKENS + 1, u32::MAX] {
            let mut b = two_place_net();
            b.net.places[1].initial = v;
            let err = b.build().unwrap_err();
            assert!(
                matches!(err, ModelError::TooManyTokens { ref place, what: "initial marking", .. } if place == "q"),
                "{err}"
            );
            let mut b = two_place_net();
            b.net.places[0].capacity = Some(v);
            assert!(matches!(
                b.build(),
                Err(ModelError::TooManyTokens {
                    what: "capacity",
                    ..
                })
            ));
            let mut b = two_place_net();
            b.output(0, 1, v);
            let err = b.build().unwrap_err();
            assert!(
                matches!(err, ModelError::ArcTooHeavy { ref place, .. } if place == "q"),
                "{err}"
            );
        }
        let mut b = two_place_net();
        b.net.places[1].initial = MAX_TOKENS;
        assert!(b.build().is_ok());
    }

    #[test]
    fn arc_to_missing_place_is_rejected() {
        let mut b = two_place_net();
        b.input(0, 7, 1);
        assert!(matches!(b.build(), Err(ModelError::UnknownPlace { .. })));
    }
}
