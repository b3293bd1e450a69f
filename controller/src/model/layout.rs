//! The variable layout of the MIQP: where each jerk, support bound, swing-foot memory and
//! binary of the preview lives in the variable vector.

/// Index of each variable of the MIQP.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Continuous preview steps N.
    pub steps: usize,
    /// Continuous steps per binary slot.
    pub ratio: usize,
    /// Binary slots N / ratio.
    pub slots: usize,
    /// Whether the swing-foot memory `m` exists (collision avoidance).
    pub memory: bool,
    /// Whether the terminal DCM condition's slacks `σ_x, σ_y` exist.
    pub terminal: bool,
    /// Number of variables.
    pub n: usize,
    pub(super) cont_base: usize,
    pub(super) cont_stride: usize,
    pub(super) bin_base: usize,
}

/// Position of each binary inside a slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bin {
    /// γ: 1 = double support.
    Gamma = 0,
    /// α₀: event of `a_x`.
    AlphaX = 1,
    /// α₁: event of `a_y`.
    AlphaY = 2,
    /// β₀: event of `b_x`.
    BetaX = 3,
    /// β₁: event of `b_y`.
    BetaY = 4,
    /// δ: foot configuration.
    Delta = 5,
}

/// Binaries per slot.
pub const BINS_PER_SLOT: usize = 6;

impl Bin {
    /// Every binary of a slot, in their order inside it.
    pub const ALL: [Bin; BINS_PER_SLOT] = [
        Bin::Gamma,
        Bin::AlphaX,
        Bin::AlphaY,
        Bin::BetaX,
        Bin::BetaY,
        Bin::Delta,
    ];
}

impl Layout {
    pub(super) fn new(steps: usize, ratio: usize, memory: bool, terminal: bool) -> Self {
        let slots = steps / ratio;
        let cont_base = 2 * steps;
        let cont_stride = if memory { 5 } else { 4 };
        // With memory, one extra variable holds m before the preview (the last swing foot);
        // then the two terminal slacks.
        let bin_base =
            cont_base + cont_stride * slots + usize::from(memory) + 2 * usize::from(terminal);
        Layout {
            steps,
            ratio,
            slots,
            memory,
            terminal,
            n: bin_base + BINS_PER_SLOT * slots,
            cont_base,
            cont_stride,
            bin_base,
        }
    }

    /// Jerk of axis `axis` over the interval ending at continuous step `j` (1-based).
    pub fn u(&self, j: usize, axis: usize) -> usize {
        debug_assert!((1..=self.steps).contains(&j) && axis < 2);
        2 * (j - 1) + axis
    }

    /// Upper bound `a` of slot `s`, axis `axis`.
    pub fn a(&self, s: usize, axis: usize) -> usize {
        self.cont_base + self.cont_stride * s + axis
    }

    /// Lower bound `b` of slot `s`, axis `axis`.
    pub fn b(&self, s: usize, axis: usize) -> usize {
        self.cont_base + self.cont_stride * s + 2 + axis
    }

    /// Swing-foot memory of slot `s` (with collision avoidance).
    pub fn m(&self, s: usize) -> usize {
        debug_assert!(self.memory);
        self.cont_base + self.cont_stride * s + 4
    }

    /// Swing-foot memory before the preview (with collision avoidance).
    pub fn m_init(&self) -> usize {
        debug_assert!(self.memory);
        self.cont_base + self.cont_stride * self.slots
    }

    /// Slack of the terminal DCM condition on `axis` (with the condition).
    pub fn slack(&self, axis: usize) -> usize {
        debug_assert!(self.terminal && axis < 2);
        self.cont_base + self.cont_stride * self.slots + usize::from(self.memory) + axis
    }

    /// Binary `which` of slot `s`.
    pub fn bin(&self, s: usize, which: Bin) -> usize {
        self.bin_base + BINS_PER_SLOT * s + which as usize
    }

    /// Indices of all binaries, in time order.
    pub fn binaries(&self) -> std::ops::Range<usize> {
        self.bin_base..self.n
    }

    /// First continuous step of slot `s` (1-based), where its events happen.
    pub fn slot_start(&self, s: usize) -> usize {
        s * self.ratio + 1
    }

    /// Slot holding continuous step `j` (1-based).
    pub fn slot_of(&self, j: usize) -> usize {
        (j - 1) / self.ratio
    }
}
