"""One sample of every rsrl_msgs type, with non-trivial arrays and stamps, for the interface test.

Imported by the test (to compare) and by tests/interface_publisher.py (to publish), so both
sides build exactly the same values without sharing a process.
"""
from rsrl_msgs.msg import Action, EnvStep, EpisodeSummary, RiskReport, RiskRow
from rsrl_msgs.srv import Reset


def _stamp(header, sec, nanosec, frame_id):
    header.stamp.sec = sec
    header.stamp.nanosec = nanosec
    header.frame_id = frame_id


def env_step() -> EnvStep:
    m = EnvStep()
    _stamp(m.header, 1765500000, 123456789, "CartPole")
    m.env_id = [0, 1, 2]
    m.episode = [7, 7, 4294967295]
    m.step = [0, 199, 12]
    m.observation_size = 4
    m.observation = [0.01, -0.02, 0.03, -0.04, 1.5, -2.5, 0.2, 1e-300, -1e300, 3.25, 0.0, -0.0]
    m.reward = [0.0, 1.0, -1.0]
    m.terminated = [False, True, False]
    m.truncated = [False, False, True]
    m.pole_length = [0.5, 0.7, 0.2]
    m.parameter_names = ["pole_length", "masspole"]
    m.parameter_values = [0.5, 0.1, 0.7, 0.1, 0.2, 0.25]
    return m


def action() -> Action:
    m = Action()
    _stamp(m.header, 1765500001, 999999999, "")
    m.env_id = [0, 1, 2]
    m.episode = [7, 7, 4294967295]
    m.step = [0, 199, 12]
    m.action = [1, 0, -2147483648]
    m.action_values = [0.25, -3.0, 1e-30]
    return m


def episode_summary() -> EpisodeSummary:
    m = EpisodeSummary()
    _stamp(m.header, 1765500002, 5, "")
    m.env_id = 3
    m.episode = 41
    m.mode = "eval"
    m.episode_return = 187.0
    m.discounted_return = 84.4137
    m.length = 187
    m.terminated = True
    m.pole_length = 0.65
    m.parameter_names = ["pole_mass", "gravity"]
    m.parameter_values = [7.5, 9.81]
    m.algorithm = "r_ac"
    m.beta = -0.001
    m.training_episodes = 500
    return m


def risk_report() -> RiskReport:
    m = RiskReport()
    _stamp(m.header, 1765500003, 77, "")
    m.algorithm = "r_reinforce"
    m.beta = -0.1
    m.alphas = [0.1, 0.9]
    rows = []
    for length, n in ((0.2, 50), (0.5, 100), (0.8, 3)):
        row = RiskRow()
        row.pole_length = length
        row.num_episodes = n
        row.mean = 150.0 + length
        row.std = 12.5
        row.value_at_risk = [90.0, 200.0]
        row.cvar = [80.25, 187.5]
        row.cvar_conditional_mean = [80.0, 187.0]
        rows.append(row)
    m.rows = rows
    return m


def reset_request() -> Reset.Request:
    r = Reset.Request()
    r.use_seed = True
    r.seed = -123456789012
    return r


SAMPLES = {
    "env_step": (EnvStep, env_step),
    "action": (Action, action),
    "episode_summary": (EpisodeSummary, episode_summary),
    "risk_report": (RiskReport, risk_report),
}
