UPDATE traffic_light_status SET status = 'purple', lane_connector_id = -1;
