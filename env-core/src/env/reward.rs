//! The reward terms, named once, in summation order.

/// Names of the reward terms, in summation order.
pub const REWARD_TERMS: [&str; N_REWARD_TERMS] = [
    "pos", "ori", "effort", "smooth", "alive", "success", "crash", "grasp",
];

/// Number of reward terms.
pub const N_REWARD_TERMS: usize = 8;
