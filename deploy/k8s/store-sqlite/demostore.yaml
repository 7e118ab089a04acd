# The demonstration store on SQLite: one writer process per database file, so one replica, as a
# StatefulSet whose volume claim stays with the pod across restarts and rescheduling. Never
# scale it past 1 (a second pod would get a second, empty database). Apply this directory or
# ../store-postgresql, not both.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: demostore
  labels:
    app.kubernetes.io/name: demostore
    app.kubernetes.io/part-of: robotteam
spec:
  serviceName: demostore
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: demostore
  template:
    metadata:
      labels:
        app.kubernetes.io/name: demostore
        app.kubernetes.io/part-of: robotteam
    spec:
      terminationGracePeriodSeconds: 15
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: demostore
          image: robotteam:latest
          command: ["demostore"]
          args:
            - --listen=0.0.0.0:50051
            - --metrics-listen=0.0.0.0:9101
            - --db=/var/lib/robotteam/demostore/demostore.db
            - --token-file=/run/secrets/robotteam/tokens
          envFrom:
            - configMapRef:
                name: robotteam-config
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9101
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
          livenessProbe:
            tcpSocket:
              port: grpc
            initialDelaySeconds: 10
            periodSeconds: 20
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: db
              mountPath: /var/lib/robotteam/demostore
            - name: tokens
              mountPath: /run/secrets/robotteam
              readOnly: true
      volumes:
        - name: tokens
          secret:
            secretName: robotteam-tokens
  volumeClaimTemplates:
    - metadata:
        name: db
        labels:
          app.kubernetes.io/name: demostore
          app.kubernetes.io/part-of: robotteam
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
