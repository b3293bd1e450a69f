//! The search for the largest recovered push: bracket, bisection on the force magnitude, and
//! the monotonicity probes below the result.

use serde::Serialize;

/// What one run at one force gave.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Outcome {
    /// The robot fell.
    pub fell: bool,
    /// When (s).
    pub fall_time_s: Option<f64>,
    /// Mean CoM velocity of the recovery window (m/s) (`None` when the run did not reach it).
    pub velocity: Option<[f64; 2]>,
    /// Mean CoM velocity over the 2 s right after the push (m/s), for comparison.
    pub velocity_after_push: Option<[f64; 2]>,
    /// No fall, and the velocity back to the command.
    pub recovered: bool,
}

/// Why a probe was run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Purpose {
    /// The upper end of the bracket (and its doublings).
    Bracket,
    /// A bisection step.
    Bisection,
    /// A force below the result, to check monotonicity.
    Monotonicity,
}

/// One run of the search.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Probe {
    /// The force magnitude (N).
    pub force_n: f64,
    /// Why it was run.
    pub purpose: Purpose,
    /// What it gave.
    #[serde(flatten)]
    pub outcome: Outcome,
}

/// How the search proceeds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SearchSettings {
    /// Stop bisecting when the bracket is this narrow (N).
    pub resolution_n: f64,
    /// At most this many bisection steps (`None`: until the resolution).
    pub max_bisections: Option<usize>,
    /// Doublings of the upper end while it is still recovered.
    pub max_doublings: usize,
    /// Also run the fractions [`MONOTONICITY_FRACTIONS`] of the result.
    pub monotonicity: bool,
}

/// The fractions of the largest recovered force that the monotonicity probes run.
pub const MONOTONICITY_FRACTIONS: [f64; 3] = [0.25, 0.5, 0.75];

/// The result of a search.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SearchResult {
    /// The largest force found recovered (N) (0 when none was).
    pub max_recovered_n: f64,
    /// The smallest force found not recovered above it (N); `None` when every force up to the
    /// last doubling was recovered.
    pub first_failure_n: Option<f64>,
    /// A force below a recovered one fell.
    pub non_monotone: bool,
    /// Every run, in the order run.
    pub probes: Vec<Probe>,
}

/// Searches the largest recovered force from the bracket `[0, upper_n]` (0 N is recovered:
/// not run). The upper end is run first and doubled while recovered; then the bracket is
/// bisected; then the monotonicity probes run. `run` runs one force.
pub fn search<E>(
    upper_n: f64,
    settings: &SearchSettings,
    mut run: impl FnMut(f64) -> Result<Outcome, E>,
) -> Result<SearchResult, E> {
    let mut probes = Vec::new();
    let mut probe = |force_n: f64, purpose: Purpose, probes: &mut Vec<Probe>| {
        let outcome = run(force_n)?;
        probes.push(Probe {
            force_n,
            purpose,
            outcome,
        });
        Ok::<bool, E>(outcome.recovered)
    };
    let (mut lo, mut hi) = (0.0, upper_n);
    let mut failed = false;
    for _ in 0..=settings.max_doublings {
        if probe(hi, Purpose::Bracket, &mut probes)? {
            lo = hi;
            hi *= 2.0;
        } else {
            failed = true;
            break;
        }
    }
    if failed {
        let mut steps = 0;
        while hi - lo > settings.resolution_n && settings.max_bisections.is_none_or(|m| steps < m) {
            let mid = (lo + hi) / 2.0;
            if probe(mid, Purpose::Bisection, &mut probes)? {
                lo = mid;
            } else {
                hi = mid;
            }
            steps += 1;
        }
    }
    if settings.monotonicity && lo > 0.0 {
        for f in MONOTONICITY_FRACTIONS {
            probe(f * lo, Purpose::Monotonicity, &mut probes)?;
        }
    }
    Ok(SearchResult {
        max_recovered_n: lo,
        first_failure_n: failed.then_some(hi),
        non_monotone: non_monotone(&probes),
        probes,
    })
}

/// A probe fell at a force below that of a recovered one.
pub fn non_monotone(probes: &[Probe]) -> bool {
    let best = probes
        .iter()
        .filter(|p| p.outcome.recovered)
        .map(|p| p.force_n)
        .fold(0.0, f64::max);
    probes.iter().any(|p| p.outcome.fell && p.force_n < best)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(recovered: bool, fell: bool) -> Outcome {
        Outcome {
            fell,
            fall_time_s: fell.then_some(1.5),
            velocity: Some([0.0; 2]),
            velocity_after_push: Some([0.0; 2]),
            recovered,
        }
    }

    fn settings() -> SearchSettings {
        SearchSettings {
            resolution_n: 2.0,
            max_bisections: None,
            max_doublings: 3,
            monotonicity: true,
        }
    }

    /// A robot that recovers up to `limit` N and falls above.
    fn threshold(limit: f64) -> impl FnMut(f64) -> Result<Outcome, ()> {
        move |f| Ok(outcome(f <= limit, f > limit))
    }

    #[test]
    fn bisection_finds_the_threshold_to_the_resolution() {
        let r = search(150.0, &settings(), threshold(83.0)).unwrap();
        assert!(
            r.max_recovered_n <= 83.0 && r.max_recovered_n > 81.0,
            "{r:?}"
        );
        let hi = r.first_failure_n.unwrap();
        assert!(hi > 83.0 && hi - r.max_recovered_n <= 2.0, "{r:?}");
        assert_eq!(r.probes[0].force_n, 150.0);
        assert_eq!(r.probes[0].purpose, Purpose::Bracket);
        // 150 → 75 ... 2 N: 7 halvings, then the 3 monotonicity probes.
        assert_eq!(r.probes.len(), 1 + 7 + 3, "{:?}", r.probes);
        let m: Vec<f64> = r.probes[8..].iter().map(|p| p.force_n).collect();
        assert_eq!(m, [0.25, 0.5, 0.75].map(|f| f * r.max_recovered_n));
        assert!(!r.non_monotone);
    }

    #[test]
    fn the_bracket_doubles_while_recovered() {
        let r = search(50.0, &settings(), threshold(130.0)).unwrap();
        let brackets: Vec<f64> = r
            .probes
            .iter()
            .filter(|p| p.purpose == Purpose::Bracket)
            .map(|p| p.force_n)
            .collect();
        assert_eq!(brackets, [50.0, 100.0, 200.0]);
        assert!((r.max_recovered_n - 130.0).abs() <= 2.0);
        let strong = search(50.0, &settings(), threshold(1e9)).unwrap();
        assert_eq!(strong.first_failure_n, None);
        assert_eq!(
            strong.max_recovered_n, 400.0,
            "50 doubled 3 times, all recovered"
        );
    }

    #[test]
    fn coarse_search_and_nothing_recovered() {
        let s = SearchSettings {
            resolution_n: 10.0,
            max_bisections: Some(3),
            monotonicity: false,
            ..settings()
        };
        let r = search(220.0, &s, threshold(83.0)).unwrap();
        assert_eq!(r.probes.len(), 4, "the bracket and 3 bisections");
        assert_eq!(r.max_recovered_n, 82.5, "110 fell, 55 and 82.5 recovered");
        assert_eq!(r.first_failure_n, Some(110.0));
        let none = search(220.0, &settings(), threshold(-1.0)).unwrap();
        assert_eq!(none.max_recovered_n, 0.0);
        assert!(none
            .probes
            .iter()
            .all(|p| p.purpose != Purpose::Monotonicity));
        let err: Result<SearchResult, &str> = search(10.0, &settings(), |_| Err("boom"));
        assert_eq!(err.unwrap_err(), "boom");
    }

    #[test]
    fn a_fall_below_a_recovered_force_is_non_monotone() {
        // Recovers below 100 N except for a window around 25 N where it falls.
        let r = search(150.0, &settings(), |f| {
            let bad = (20.0..30.0).contains(&f);
            Ok::<_, ()>(outcome(f <= 100.0 && !bad, f > 100.0 || bad))
        })
        .unwrap();
        assert!(r.non_monotone, "{:?}", r.probes);
        // A non-recovered run without a fall below a recovered one is not flagged.
        let slow =
            |f: f64| Ok::<_, ()>(outcome(f <= 100.0 && !(20.0..30.0).contains(&f), f > 100.0));
        assert!(!search(150.0, &settings(), slow).unwrap().non_monotone);
    }
}
