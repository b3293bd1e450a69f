//! [`TickParams`] as one line of text, exactly (every float as the hex of its bits): a run's ticks
//! recorded once and replayed through [`WalkingModel::update`](super::WalkingModel::update) by
//! the tests that pin the tick's numbers and by the model-update benchmark.

use super::TickParams;

impl TickParams {
    /// The parameters as one line of space-separated fields (floats as the hex of their bits).
    pub fn to_record(&self) -> String {
        let mut f: Vec<String> = Vec::new();
        let mut float = |v: f64| f.push(format!("{:016x}", v.to_bits()));
        self.com.iter().flatten().for_each(|&v| float(v));
        self.a0.iter().for_each(|&v| float(v));
        self.b0.iter().for_each(|&v| float(v));
        self.vel_ref.iter().for_each(|&v| float(v));
        self.pos_ref.iter().for_each(|&v| float(v));
        self.swing_origin_sum.iter().for_each(|&v| float(v));
        let bit = |b: bool| if b { "1" } else { "0" };
        f.push(bit(self.double_support).into());
        f.push(bit(self.delta).into());
        f.push(self.last_event.iter().map(|&b| bit(b)).collect());
        f.push(self.phase_steps.to_string());
        f.push(match self.last_swing_left {
            Some(true) => "L".into(),
            Some(false) => "R".into(),
            None => "-".into(),
        });
        f.join(" ")
    }

    /// Parses a line written by [`TickParams::to_record`]; `None` if it is not one.
    pub fn from_record(line: &str) -> Option<TickParams> {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() != 21 {
            return None;
        }
        let float = |i: usize| u64::from_str_radix(f[i], 16).ok().map(f64::from_bits);
        let pair = |i: usize| Some([float(i)?, float(i + 1)?]);
        let bit = |s: &str| match s {
            "1" => Some(true),
            "0" => Some(false),
            _ => None,
        };
        let events: Vec<bool> = f[18]
            .chars()
            .map(|c| bit(c.encode_utf8(&mut [0; 4])))
            .collect::<Option<_>>()?;
        Some(TickParams {
            com: [
                [float(0)?, float(1)?, float(2)?],
                [float(3)?, float(4)?, float(5)?],
            ],
            a0: pair(6)?,
            b0: pair(8)?,
            vel_ref: pair(10)?,
            pos_ref: pair(12)?,
            swing_origin_sum: pair(14)?,
            double_support: bit(f[16])?,
            delta: bit(f[17])?,
            last_event: events.try_into().ok()?,
            phase_steps: f[19].parse().ok()?,
            last_swing_left: match f[20] {
                "L" => Some(true),
                "R" => Some(false),
                "-" => None,
                _ => None?,
            },
        })
    }
}
