//! The caller's output buffers of a step, and each environment's slots of them.

/// An agent step under way in one environment.
#[derive(Debug, Clone, Copy)]
pub(super) struct Step {
    /// the action, clipped to [-1, 1]
    pub(super) a: [f64; 2],
    /// the demands' rates the action asks (force/stiffness kind, rate action), N/s and N/(m s)
    pub(super) rate: [f64; 2],
    /// the rates the controller was told at the last sample
    pub(super) told: [f64; 2],
    /// what went wrong so far ([`flag`](super::flag) bits)
    pub(super) flags: u8,
}

/// How one environment's agent step ended: what its slots receive.
#[derive(Debug, Clone, Copy)]
pub(super) struct StepEnd {
    /// the step's reward
    pub(super) reward: f64,
    /// the episode ended (an end stop, or the integration diverged)
    pub(super) terminated: bool,
    /// the episode hit max_episode_steps
    pub(super) truncated: bool,
    /// why ([`flag`](super::flag) bits)
    pub(super) flags: u8,
}

/// One environment's slots of the step's output buffers.
pub(super) struct Slot<'a> {
    pub(super) obs: &'a mut [f32],
    pub(super) final_obs: &'a mut [f32],
    pub(super) reward: &'a mut f64,
    pub(super) terminated: &'a mut bool,
    pub(super) truncated: &'a mut bool,
    pub(super) flags: &'a mut u8,
}

/// The caller's output buffers of [`VecEnv::step`], one entry (or one row
/// of `obs_dim`) per environment.
pub struct StepOut<'a> {
    /// observations, N x obs_dim
    pub obs: &'a mut [f32],
    /// the last observation of an episode that same-step autoreset ended
    /// (rows of other environments untouched), N x obs_dim
    pub final_obs: &'a mut [f32],
    /// rewards, N
    pub reward: &'a mut [f64],
    /// terminated, N
    pub terminated: &'a mut [bool],
    /// truncated, N
    pub truncated: &'a mut [bool],
    /// [`flag`] bits, N
    pub flags: &'a mut [u8],
}

/// Owned buffers for [`VecEnv::step`] (allocated once; a caller that
/// steps in a loop keeps one and hands out [`StepBuffers::out`] each step).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepBuffers {
    /// observations, N x obs_dim
    pub obs: Vec<f32>,
    /// same-step autoreset's last observations, N x obs_dim
    pub final_obs: Vec<f32>,
    /// rewards, N
    pub reward: Vec<f64>,
    /// terminated, N
    pub terminated: Vec<bool>,
    /// truncated, N
    pub truncated: Vec<bool>,
    /// [`flag`] bits, N
    pub flags: Vec<u8>,
}

impl StepBuffers {
    /// Zeroed buffers for `n` environments of `obs_dim` observation entries.
    pub fn new(n: usize, obs_dim: usize) -> Self {
        Self {
            obs: vec![0.0; n * obs_dim],
            final_obs: vec![0.0; n * obs_dim],
            reward: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            flags: vec![0; n],
        }
    }

    /// The buffers as a step's output.
    pub fn out(&mut self) -> StepOut<'_> {
        StepOut {
            obs: &mut self.obs,
            final_obs: &mut self.final_obs,
            reward: &mut self.reward,
            terminated: &mut self.terminated,
            truncated: &mut self.truncated,
            flags: &mut self.flags,
        }
    }
}

/// One unit's chunks of the six output buffers (obs, final_obs, reward;
/// terminated, truncated, flags), nested as [`VecEnv::step`](super::VecEnv::step)'s
/// `zip`s make them.
pub(super) type ZippedChunks<'a> =
    (((&'a mut [f32], &'a mut [f32]), &'a mut [f64]), ((&'a mut [bool], &'a mut [bool]), &'a mut [u8]));

/// The unit's chunks as a [`StepOut`].
pub(super) fn step_out(
    (((obs, final_obs), reward), ((terminated, truncated), flags)): ZippedChunks<'_>,
) -> StepOut<'_> {
    StepOut { obs, final_obs, reward, terminated, truncated, flags }
}

/// Environment `i`'s slots of `o` (rows of `d` observation entries).
pub(super) fn slot<'b>(o: &'b mut StepOut<'_>, i: usize, d: usize) -> Slot<'b> {
    Slot {
        obs: &mut o.obs[i * d..(i + 1) * d],
        final_obs: &mut o.final_obs[i * d..(i + 1) * d],
        reward: &mut o.reward[i],
        terminated: &mut o.terminated[i],
        truncated: &mut o.truncated[i],
        flags: &mut o.flags[i],
    }
}
