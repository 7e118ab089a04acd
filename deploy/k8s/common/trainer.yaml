# The trainer: one replica. Its job queue and records live in --data-dir, so a second replica
# would be a second, separate queue; Recreate keeps two from sharing the volume during a rollout
# (a job running at shutdown goes back to the queue and starts over).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: trainer-data
  labels:
    app.kubernetes.io/name: trainer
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
  name: trainer
  labels:
    app.kubernetes.io/name: trainer
    app.kubernetes.io/part-of: robotteam
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: trainer
  template:
    metadata:
      labels:
        app.kubernetes.io/name: trainer
        app.kubernetes.io/part-of: robotteam
    spec:
      # The services drain in-flight calls for --shutdown-grace (10 s) after SIGTERM.
      terminationGracePeriodSeconds: 15
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: trainer
          image: robotteam:latest
          command: ["trainer"]
          args:
            - --listen=0.0.0.0:50052
            - --metrics-listen=0.0.0.0:9102
            - --data-dir=/var/lib/robotteam/trainer
            - --token-file=/run/secrets/robotteam/tokens
          envFrom:
            - configMapRef:
                name: robotteam-config
          env:
            # An admin's token: it reads the replay stream and uploads and promotes models.
            - name: ROBOTTEAM_TRAINER_STORE_TOKEN
              valueFrom:
                secretKeyRef:
                  name: robotteam-service-token
                  key: token
          ports:
            - name: grpc
              containerPort: 50052
            - name: metrics
              containerPort: 9102
          # Ready while grpc.health.v1 says SERVING; alive while the port answers.
          readinessProbe:
            grpc:
              port: 50052
            periodSeconds: 10
          livenessProbe:
            tcpSocket:
              port: grpc
            initialDelaySeconds: 10
            periodSeconds: 20
          # Training is the CPU-heavy part of the system: one core per job.
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/robotteam/trainer
            - name: tokens
              mountPath: /run/secrets/robotteam
              readOnly: true
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: trainer-data
        - name: tokens
          secret:
            secretName: robotteam-tokens
