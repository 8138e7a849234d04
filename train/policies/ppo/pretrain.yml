demonstrated_episodes: 1000
successful_episodes: 969
cloned_steps: 48174
action_mse: 0.16256433725357056
value_mse: 0.4635290503501892
switch_decision_agreement: 0.9432058930397034
