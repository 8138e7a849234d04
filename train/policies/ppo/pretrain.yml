demonstrated_episodes: 1000
successful_episodes: 969
cloned_steps: 48174
action_mse: 0.14751185476779938
value_mse: 0.41120922565460205
switch_decision_agreement: 0.9459459185600281
