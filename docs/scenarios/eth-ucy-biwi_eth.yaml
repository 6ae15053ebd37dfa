# A recorded crowd (ETH/UCY, see docs/real-crowds.md): the humans replay the recording, unaware of
# the robot; each episode draws its start time and a robot start/goal across the main flow.
# The path is relative to this file (the shared data folder next to the repository).
# `lrmpc scenario docs/scenarios/eth-ucy-biwi_eth.yaml` prints everything it resolves to.
name: biwi_eth
crowd: {model: replay, file: ../../../shared/data/eth-ucy/biwi_eth.txt, reactive: false}
