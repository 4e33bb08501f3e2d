"""TensorDict keys: the contract between env, actor, critic, loss and logger, named once."""

OBSERVATION = "observation"
ACTION = "action"  # the executed plan, raw (21,) [m, m/s]
ANCHOR = "anchor"  # index of the sampled anchor, int64 ()
CHAIN = "chain"  # normalised bridge states of the fine-tuned window, (K_ft + 1, 21)
LOG_PROB = "action_log_prob"  # per-decision log-probs [anchor, transitions...], (1 + K_ft,)
VALUE = "state_value"
ADVANTAGE = "advantage"
VALUE_TARGET = "value_target"
REWARD = "reward"
DONE = "done"
TERMINATED = "terminated"
