# The flags every deployment shares, as the services' environment variables
# (ROBOTTEAM_<SERVICE>_<FLAG>, docs/operations.md): where each service finds the others. Each
# Deployment reads it with envFrom; a flag on a container's args wins over it.
apiVersion: v1
kind: ConfigMap
metadata:
  name: robotteam-config
  labels:
    app.kubernetes.io/part-of: robotteam
data:
  ROBOTTEAM_TRAINER_STORE: demostore:50051
  ROBOTTEAM_PREDICTOR_STORE: demostore:50051
  ROBOTTEAM_GATEWAY_STORE: demostore:50051
  ROBOTTEAM_GATEWAY_PREDICTOR: predictor:50053
  ROBOTTEAM_DEMOSTORE_LOG_FORMAT: json
  ROBOTTEAM_TRAINER_LOG_FORMAT: json
  ROBOTTEAM_PREDICTOR_LOG_FORMAT: json
  ROBOTTEAM_GATEWAY_LOG_FORMAT: json
