# mavtool vio on EuRoC ASL folders (752 x 480 images, 20 Hz): a denser feature grid than the
# 424 x 240 defaults (the walls of the Vicon room are weakly textured). The IMU noise densities
# come from the folder's imu0/sensor.yaml.
#   mavtool vio V1_01_easy/ --config data/config/vio_euroc.yaml --eval V1_01_easy/mav0/state_groundtruth_estimate0/data.csv
frontend:
  grid_rows: 5
  grid_cols: 6
  min_per_cell: 6
  max_per_cell: 10
