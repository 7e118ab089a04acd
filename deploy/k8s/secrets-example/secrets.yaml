# The Secrets the manifests read, with placeholders only: never apply this file as it is. Create
# them instead from your own files (docs/deploy.md, "Kubernetes"):
#   kubectl create secret generic robotteam-tokens --from-file=tokens=deploy/tokens
#   kubectl create secret generic robotteam-service-token --from-literal=token="$(cat deploy/service-token)"
#   kubectl create secret generic robotteam-db --from-literal=url='postgresql://...'   # PostgreSQL only
apiVersion: v1
kind: Secret
metadata:
  name: robotteam-tokens
  labels:
    app.kubernetes.io/part-of: robotteam
type: Opaque
stringData:
  # `TOKEN ROLE` lines; the service token below must be one of its admin lines.
  tokens: |
    PLACEHOLDER-SERVICE-TOKEN admin
    PLACEHOLDER-TABLET-TOKEN demonstrator
---
apiVersion: v1
kind: Secret
metadata:
  name: robotteam-service-token
  labels:
    app.kubernetes.io/part-of: robotteam
type: Opaque
stringData:
  # The admin token trainer, predictor and gateway send to the services they call (no newline).
  token: PLACEHOLDER-SERVICE-TOKEN
---
apiVersion: v1
kind: Secret
metadata:
  name: robotteam-db
  labels:
    app.kubernetes.io/part-of: robotteam
type: Opaque
stringData:
  url: postgresql://robotteam:PLACEHOLDER@db.example:5432/robotteam
