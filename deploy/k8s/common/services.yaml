# One ClusterIP Service per robotteam service, on its default port, plus the metrics port
# (--metrics-listen) for a Prometheus that scrapes Services or Pods.
apiVersion: v1
kind: Service
metadata:
  name: demostore
  labels:
    app.kubernetes.io/name: demostore
    app.kubernetes.io/part-of: robotteam
spec:
  selector:
    app.kubernetes.io/name: demostore
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9101
      targetPort: metrics
---
apiVersion: v1
kind: Service
metadata:
  name: trainer
  labels:
    app.kubernetes.io/name: trainer
    app.kubernetes.io/part-of: robotteam
spec:
  selector:
    app.kubernetes.io/name: trainer
  ports:
    - name: grpc
      port: 50052
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9102
      targetPort: metrics
---
apiVersion: v1
kind: Service
metadata:
  name: predictor
  labels:
    app.kubernetes.io/name: predictor
    app.kubernetes.io/part-of: robotteam
spec:
  selector:
    app.kubernetes.io/name: predictor
  ports:
    - name: grpc
      port: 50053
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9103
      targetPort: metrics
---
apiVersion: v1
kind: Service
metadata:
  name: gateway
  labels:
    app.kubernetes.io/name: gateway
    app.kubernetes.io/part-of: robotteam
spec:
  selector:
    app.kubernetes.io/name: gateway
  ports:
    - name: grpc
      port: 50054
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9104
      targetPort: metrics
