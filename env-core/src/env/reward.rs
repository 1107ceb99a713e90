//! The reward terms, named once, in summation order (Gymnasium's habit: every term is
//! reported and they sum to the reward exactly).

/// Names of the reward terms, in summation order.
pub const REWARD_TERMS: [&str; N_REWARD_TERMS] = [
    "pos",
    "ori",
    "effort",
    "smooth",
    "alive",
    "success",
    "crash",
    "grasp",
    "precision",
    "body_rate",
    "joint_rate",
];

/// Number of reward terms.
pub const N_REWARD_TERMS: usize = 11;

/// The reward terms of one step (weights in [`RewardWeights`](super::RewardWeights)).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct RewardTerms {
    /// `−pos·‖p_ee − p_goal‖`.
    pub pos: f64,
    /// `−ori·angle(R_ee, R_goal)`.
    pub ori: f64,
    /// `−effort·mean(a²)`.
    pub effort: f64,
    /// `−smooth·mean((a − a_prev)²)`.
    pub smooth: f64,
    /// `alive` every step.
    pub alive: f64,
    /// `success` on the step the task succeeds.
    pub success: f64,
    /// The failure cost, see [`RewardWeights::crash`](super::RewardWeights::crash).
    pub crash: f64,
    /// `grasp` on the step the object is grasped.
    pub grasp: f64,
    /// `precision·(exp(−‖Δp‖/s_p) + exp(−angle/s_o))/2`.
    pub precision: f64,
    /// `−body_rate·‖ω_B‖²`.
    pub body_rate: f64,
    /// `−joint_rate·‖θ̇‖²`.
    pub joint_rate: f64,
}

impl RewardTerms {
    /// The terms in [`REWARD_TERMS`] order.
    pub fn to_array(&self) -> [f64; N_REWARD_TERMS] {
        [
            self.pos,
            self.ori,
            self.effort,
            self.smooth,
            self.alive,
            self.success,
            self.crash,
            self.grasp,
            self.precision,
            self.body_rate,
            self.joint_rate,
        ]
    }

    /// The reward: the terms summed in [`REWARD_TERMS`] order.
    pub fn sum(&self) -> f64 {
        self.to_array().iter().fold(0.0, |s, v| s + v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_array_follows_the_names() {
        let t = RewardTerms {
            pos: 1.0,
            ori: 2.0,
            effort: 3.0,
            smooth: 4.0,
            alive: 5.0,
            success: 6.0,
            crash: 7.0,
            grasp: 8.0,
            precision: 9.0,
            body_rate: 10.0,
            joint_rate: 11.0,
        };
        let a = t.to_array();
        for (k, name) in REWARD_TERMS.iter().enumerate() {
            let by_name = match *name {
                "pos" => t.pos,
                "ori" => t.ori,
                "effort" => t.effort,
                "smooth" => t.smooth,
                "alive" => t.alive,
                "success" => t.success,
                "crash" => t.crash,
                "grasp" => t.grasp,
                "precision" => t.precision,
                "body_rate" => t.body_rate,
                "joint_rate" => t.joint_rate,
                other => panic!("unnamed term {other}"),
            };
            assert_eq!(a[k], by_name, "{name}");
        }
        assert_eq!(t.sum(), 66.0);
    }
}
