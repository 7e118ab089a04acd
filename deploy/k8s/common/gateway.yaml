# The gateway: one replica per robot cell (it drives one team), with its manual sessions in
# --data-dir. Recreate: two gateways must never drive the same cell during a rollout.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: gateway-data
  labels:
    app.kubernetes.io/name: gateway
    app.kubernetes.io/part-of: robotteam
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 1Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: gateway
  labels:
    app.kubernetes.io/name: gateway
    app.kubernetes.io/part-of: robotteam
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: gateway
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gateway
        app.kubernetes.io/part-of: robotteam
    spec:
      terminationGracePeriodSeconds: 15
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: gateway
          image: robotteam:latest
          command: ["gateway"]
          args:
            - --listen=0.0.0.0:50054
            - --metrics-listen=0.0.0.0:9104
            - --data-dir=/var/lib/robotteam/gateway
            - --token-file=/run/secrets/robotteam/tokens
          envFrom:
            - configMapRef:
                name: robotteam-config
          env:
            - name: ROBOTTEAM_GATEWAY_STORE_TOKEN
              valueFrom:
                secretKeyRef:
                  name: robotteam-service-token
                  key: token
            - name: ROBOTTEAM_GATEWAY_PREDICTOR_TOKEN
              valueFrom:
                secretKeyRef:
                  name: robotteam-service-token
                  key: token
          ports:
            - name: grpc
              containerPort: 50054
            - name: metrics
              containerPort: 9104
          readinessProbe:
            grpc:
              port: 50054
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
            - name: data
              mountPath: /var/lib/robotteam/gateway
            - name: tokens
              mountPath: /run/secrets/robotteam
              readOnly: true
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: gateway-data
        - name: tokens
          secret:
            secretName: robotteam-tokens
