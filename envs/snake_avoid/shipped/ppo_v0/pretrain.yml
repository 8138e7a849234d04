demonstrated_episodes: 1000
successful_episodes: 968
cloned_steps: 48115
action_mse: 0.16414527595043182
value_mse: 0.5690597295761108
switch_decision_agreement: 0.9423256516456604
