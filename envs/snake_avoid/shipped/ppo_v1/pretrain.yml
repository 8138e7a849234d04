demonstrated_episodes: 1000
successful_episodes: 725
cloned_steps: 49177
action_mse: 0.2310553640127182
value_mse: 13.91920280456543
switch_decision_agreement: 0.9104459285736084
