# The predictor: stateless (it loads the promoted model from the store and follows the
# registry's watch), so it scales by replicas. Each replica is NOT_SERVING, hence not ready and
# out of the Service, until a model has been promoted; liveness only asks that the port answers,
# so that a predictor waiting for its first model is not restarted.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: predictor
  labels:
    app.kubernetes.io/name: predictor
    app.kubernetes.io/part-of: robotteam
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: predictor
  template:
    metadata:
      labels:
        app.kubernetes.io/name: predictor
        app.kubernetes.io/part-of: robotteam
    spec:
      terminationGracePeriodSeconds: 15
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
      containers:
        - name: predictor
          image: robotteam:latest
          command: ["predictor"]
          args:
            - --listen=0.0.0.0:50053
            - --metrics-listen=0.0.0.0:9103
            - --token-file=/run/secrets/robotteam/tokens
          envFrom:
            - configMapRef:
                name: robotteam-config
          env:
            - name: ROBOTTEAM_PREDICTOR_STORE_TOKEN
              valueFrom:
                secretKeyRef:
                  name: robotteam-service-token
                  key: token
          ports:
            - name: grpc
              containerPort: 50053
            - name: metrics
              containerPort: 9103
          readinessProbe:
            grpc:
              port: 50053
            periodSeconds: 10
          livenessProbe:
            tcpSocket:
              port: grpc
            initialDelaySeconds: 10
            periodSeconds: 20
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tokens
              mountPath: /run/secrets/robotteam
              readOnly: true
      volumes:
        - name: tokens
          secret:
            secretName: robotteam-tokens
