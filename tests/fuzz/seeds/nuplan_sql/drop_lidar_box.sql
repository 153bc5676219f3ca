DROP TABLE lidar_box;
