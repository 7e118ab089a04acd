# The demonstration store on PostgreSQL, which runs outside these manifests (a managed database
# or one of your own): the store keeps no local state, so it scales by replicas, all on the one
# database. --db comes from the Secret robotteam-db (key url, a libpq URI such as
# postgresql://robotteam:SECRET@db.example:5432/robotteam) through the environment, so the
# password is neither in this file nor on the command line. A database that cannot be reached
# fails the start naming the host, and the pod restarts until it can. Apply this directory or
# ../store-sqlite, not both.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: demostore
  labels:
    app.kubernetes.io/name: demostore
    app.kubernetes.io/part-of: robotteam
spec:
  replicas: 2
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
      containers:
        - name: demostore
          image: robotteam:latest
          command: ["demostore"]
          args:
            - --listen=0.0.0.0:50051
            - --metrics-listen=0.0.0.0:9101
            - --token-file=/run/secrets/robotteam/tokens
          envFrom:
            - configMapRef:
                name: robotteam-config
          env:
            - name: ROBOTTEAM_DEMOSTORE_DB
              valueFrom:
                secretKeyRef:
                  name: robotteam-db
                  key: url
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9101
          # Not ready (out of the Service) while its database cannot be reached.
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
            - name: tokens
              mountPath: /run/secrets/robotteam
              readOnly: true
      volumes:
        - name: tokens
          secret:
            secretName: robotteam-tokens
