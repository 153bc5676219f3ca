UPDATE scenario_payloads SET codec = 'protobuf+lz4';
