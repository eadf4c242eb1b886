//! How many bytes exploration may hold, and how the default is found.
//!
//! An unbounded net fills `--max-states` (50 million) long after it has
//! filled memory: thirty source-fed places abort the process at 3.6 GB
//! under a 4 GB cap. So exploration also keeps to a byte budget, checked
//! whenever the state table, the packed markings, the edges or their
//! offsets are about to grow, never per state: growth is geometric, so the
//! check runs a few dozen times in a whole exploration. What it counts is
//! capacity, the address space asked for, since that is what an
//! address-space limit refuses; where something is copied as it grows
//! (the state table when it is rebuilt, arrays still too small for their
//! own mapping), the old copy counts too.
//!
//! The default budget is [`BUDGET_FRACTION`] of the least of what the
//! system allows: the memory available now (`MemAvailable` in
//! `/proc/meminfo`), the soft address-space limit (`ulimit -v`,
//! `RLIMIT_AS`) and the cgroup's limit (`memory.max` of the process's
//! cgroup and of each cgroup above it). Half leaves room for what is not
//! counted: the net, the allocator's own overhead, and after exploration
//! the chain and the solver. Where none of them can be read there is no
//! budget but `--max-states`.

/// The share of the tightest system limit that exploration takes by
/// default: one half, as `(numerator, denominator)`.
pub const BUDGET_FRACTION: (u64, u64) = (1, 2);

/// What limits a process's memory, in bytes; `None` where unknown or
/// unlimited.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MemoryLimits {
    /// Memory the system can give without swapping (`MemAvailable`).
    pub available: Option<u64>,
    /// The soft address-space limit (`RLIMIT_AS`).
    pub address_space: Option<u64>,
    /// The least `memory.max` of the process's cgroup and its ancestors.
    pub cgroup: Option<u64>,
}

impl MemoryLimits {
    /// The limits of this process, as far as they can be read.
    pub fn of_process() -> Self {
        Self {
            available: std::fs::read_to_string("/proc/meminfo")
                .ok()
                .and_then(|t| mem_available(&t)),
            address_space: address_space_limit(),
            cgroup: cgroup_limit(),
        }
    }

    /// [`BUDGET_FRACTION`] of the least limit known, or `None` when none is.
    pub fn budget(&self) -> Option<usize> {
        let least = [self.available, self.address_space, self.cgroup]
            .into_iter()
            .flatten()
            .min()?;
        let (num, den) = BUDGET_FRACTION;
        let bytes = u128::from(least) * u128::from(num) / u128::from(den);
        Some(usize::try_from(bytes).unwrap_or(usize::MAX))
    }
}

/// The budget exploration takes when none is given: [`MemoryLimits::budget`]
/// of this process.
pub fn default_budget() -> Option<usize> {
    MemoryLimits::of_process().budget()
}

/// `MemAvailable` of a `/proc/meminfo` text, in bytes.
fn mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo
        .lines()
        .find_map(|l| l.strip_prefix("MemAvailable:"))?;
    let mut words = line.split_whitespace();
    let value: u64 = words.next()?.parse().ok()?;
    let unit = match words.next() {
        Some("kB") => 1024,
        None => 1,
        Some(_) => return None,
    };
    value.checked_mul(unit)
}

/// A cgroup v2 `memory.max` text: bytes, or `None` for `max`.
fn memory_max(text: &str) -> Option<u64> {
    text.trim().parse().ok()
}

/// The cgroup v2 path of this process from a `/proc/self/cgroup` text
/// (the `0::/PATH` line).
fn cgroup_path(proc_self_cgroup: &str) -> Option<&str> {
    proc_self_cgroup
        .lines()
        .find_map(|l| l.strip_prefix("0::"))
        .map(str::trim)
}

/// The directories whose `memory.max` bound a process in cgroup `path`,
/// under the cgroup file system mounted at `root`: its own and each one
/// above it, up to `root` itself.
fn cgroup_dirs(root: &str, path: &str) -> Vec<String> {
    let mut dirs = vec![root.to_string()];
    let mut at = root.to_string();
    for part in path.split('/').filter(|p| !p.is_empty() && *p != "..") {
        at = format!("{at}/{part}");
        dirs.push(at.clone());
    }
    dirs
}

/// The least `memory.max` bounding this process.
fn cgroup_limit() -> Option<u64> {
    const ROOT: &str = "/sys/fs/cgroup";
    let own = std::fs::read_to_string("/proc/self/cgroup").unwrap_or_default();
    cgroup_dirs(ROOT, cgroup_path(&own).unwrap_or(""))
        .iter()
        .filter_map(|d| std::fs::read_to_string(format!("{d}/memory.max")).ok())
        .filter_map(|t| memory_max(&t))
        .min()
}

/// The soft `RLIMIT_AS`, unless unlimited.
fn address_space_limit() -> Option<u64> {
    #[cfg(target_os = "linux")]
    {
        let mut limit = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: getrlimit only writes the struct it is given, which is
        // a live, initialized local; it is read only when the call succeeds.
        let ok = unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut limit) } == 0;
        (ok && limit.rlim_cur != libc::RLIM_INFINITY).then_some(limit.rlim_cur)
    }
    #[cfg(not(target_os = "linux"))]
    None
}

/// A byte budget for exploration: what may be held at the worst moment of
/// any growth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Budget {
    /// The bytes.
    pub(super) limit: usize,
}

/// Something exploration holds about to grow from `old` bytes to `new`;
/// the old copy lives on while the new one is filled when `copied`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Growth {
    pub(super) old: usize,
    pub(super) new: usize,
    pub(super) copied: bool,
}

impl Growth {
    /// Two things growing at once, counted as one.
    pub(super) fn and(self, other: Self) -> Self {
        Self {
            old: self.old + other.old,
            new: self.new + other.new,
            copied: self.copied | other.copied,
        }
    }
}

impl Budget {
    /// Whether exploration, holding `held` bytes, may make the `growths`,
    /// one after another.
    #[cold]
    #[inline(never)]
    pub(super) fn admits(self, held: usize, growths: &[Growth]) -> bool {
        let mut held = held;
        for g in growths {
            let peak = if g.copied {
                held.saturating_add(g.new)
            } else {
                held.saturating_sub(g.old).saturating_add(g.new)
            };
            if peak > self.limit {
                return false;
            }
            held = held.saturating_sub(g.old).saturating_add(g.new);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MEMINFO: &str = "MemTotal:       24000000 kB\n\
                           MemFree:        11000000 kB\n\
                           MemAvailable:   16000000 kB\n\
                           Buffers:          100000 kB\n";

    #[test]
    fn the_default_budget_is_half_the_least_of_available_memory_rlimit_and_cgroup() {
        let available = mem_available(MEMINFO);
        assert_eq!(available, Some(16_000_000 * 1024));
        let all = MemoryLimits {
            available,
            address_space: Some(4 << 30),
            cgroup: Some(8 << 30),
        };
        assert_eq!(all.budget(), Some(2 << 30));
        let cgroup_least = MemoryLimits {
            cgroup: Some(1 << 30),
            ..all
        };
        assert_eq!(cgroup_least.budget(), Some(512 << 20));
        let only_available = MemoryLimits {
            available,
            ..MemoryLimits::default()
        };
        assert_eq!(only_available.budget(), Some(8_000_000 * 1024));
        assert_eq!(MemoryLimits::default().budget(), None);
        // Limits past what usize holds saturate instead of wrapping.
        let huge = MemoryLimits {
            address_space: Some(u64::MAX),
            ..MemoryLimits::default()
        };
        assert!(huge.budget().is_some());
    }

    #[test]
    fn limit_files_that_say_unlimited_or_cannot_be_read_give_no_limit() {
        assert_eq!(memory_max("max\n"), None);
        assert_eq!(memory_max("1073741824\n"), Some(1 << 30));
        assert_eq!(memory_max(""), None);
        assert_eq!(mem_available("MemTotal: 1 kB\n"), None);
        assert_eq!(mem_available("MemAvailable: lots kB\n"), None);
        assert_eq!(
            mem_available("MemAvailable: 99999999999999999999 kB\n"),
            None
        );
    }

    #[test]
    fn a_process_is_bounded_by_its_cgroup_and_every_cgroup_above_it() {
        let own = "12:pids:/x\n0::/user.slice/session-1.scope\n";
        assert_eq!(cgroup_path(own), Some("/user.slice/session-1.scope"));
        assert_eq!(
            cgroup_dirs("/sys/fs/cgroup", "/user.slice/session-1.scope"),
            [
                "/sys/fs/cgroup",
                "/sys/fs/cgroup/user.slice",
                "/sys/fs/cgroup/user.slice/session-1.scope"
            ]
        );
        // In a container the cgroup is its root; `..` never climbs out.
        assert_eq!(cgroup_dirs("/sys/fs/cgroup", "/"), ["/sys/fs/cgroup"]);
        assert_eq!(cgroup_dirs("/r", "/../a"), ["/r", "/r/a"]);
        assert_eq!(cgroup_path("1:cpu:/a\n"), None);
    }

    #[test]
    fn growth_counts_the_old_copy_only_while_both_live() {
        let b = Budget { limit: 100 };
        let g = |old, new, copied| Growth { old, new, copied };
        // Held 60 of which 20 grow to 40: 80 after, or 100 while copying.
        assert!(b.admits(60, &[g(20, 40, false)]));
        assert!(b.admits(60, &[g(20, 40, true)]));
        assert!(!b.admits(60, &[g(20, 41, true)]));
        assert!(!b.admits(60, &[g(20, 61, false)]));
        // One after another: 60 → 80 → 100, and one byte more is refused.
        assert!(b.admits(60, &[g(20, 40, false), g(10, 30, false)]));
        assert!(!b.admits(60, &[g(20, 40, false), g(10, 31, false)]));
        assert_eq!(g(1, 2, false).and(g(3, 4, true)), g(4, 6, true));
    }

    #[test]
    fn this_process_has_some_budget_on_linux() {
        if cfg!(target_os = "linux") {
            assert!(default_budget().is_some_and(|b| b > 0));
        }
    }
}
