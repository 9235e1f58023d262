!---------------------------------------------------------------------------------------------
! AUTO-07p equation file: the crank-inerter isolator of Fig. 15 (paper eq 32, non-dimensional)
!
!   (1 + mu A(y)) y'' + mu B(y) y'^2 + 2 xi y' + y = F_e cos(Omega tau)
!
! made autonomous, as AUTO-07p's forced-system demos do, by a pair of states whose asymptotically
! stable periodic solution is (sin(Omega tau), cos(Omega tau)):
!   U(1) = y, U(2) = y', U(3) -> sin, U(4) -> cos.
! Parameters: PAR(1) = Omega, PAR(2) = mu_in, PAR(3) = xi, PAR(4) = F_e, PAR(5) = L = l/r,
! PAR(6) = X_B0 = x_B0/r, PAR(11) = period (2 pi / Omega),
! PAR(12) = max |y| over the orbit (set in PVLS: the dead-point stop, UZSTOP on 0.99),
! PAR(13) = peak TR = max |F_e cos(theta) - y''| / F_e over the orbit (set in PVLS).
! A(y) = (dphi/dy)^2 and B = A'/2 follow src/model/geometry.rs (factored radicand, r = 1).
! The starting frequency comes from the environment variable ISOLATOR_OMEGA0 (the driver sets it),
! and PVLS needs NTST and NCOL from ISOLATOR_NTST / ISOLATOR_NCOL to walk the whole mesh.
!---------------------------------------------------------------------------------------------

      SUBROUTINE COEFFS(Y, L, X0, A, B, DA, DB)
      ! a, b and their slopes in y (geometry.rs `coefficients`, r = 1)
      IMPLICIT NONE
      DOUBLE PRECISION, INTENT(IN) :: Y, L, X0
      DOUBLE PRECISION, INTENT(OUT) :: A, B, DA, DB
      DOUBLE PRECISION U, U2, N, D, S, G, DG, L2
      L2 = L*L
      U = X0 - Y
      U2 = U*U
      N = U2 + L2 - 1.0D0
      D = (L + 1.0D0 - U)*(L - 1.0D0 + U)*(U + 1.0D0 - L)*(U + 1.0D0 + L)
      S = 1.0D0 + L2 - U2
      A = N*N/(U2*D)
      G = 1.0D0/U + 2.0D0*U*S/D - 2.0D0*U/N
      DG = -1.0D0/U2 + (2.0D0*(1.0D0 + L2) - 6.0D0*U2)/D - 8.0D0*U2*S*S/(D*D) - 2.0D0/N &
           + 4.0D0*U2/(N*N)
      B = A*G
      DA = 2.0D0*B
      DB = A*(2.0D0*G*G - DG)
      END SUBROUTINE COEFFS

      DOUBLE PRECISION FUNCTION ACCEL(U, PAR)
      ! y'' from the state (eq 32 solved for y''), the forcing cosine being U(4)
      IMPLICIT NONE
      DOUBLE PRECISION, INTENT(IN) :: U(4), PAR(*)
      DOUBLE PRECISION A, B, DA, DB
      CALL COEFFS(U(1), PAR(5), PAR(6), A, B, DA, DB)
      ACCEL = (PAR(4)*U(4) - 2.0D0*PAR(3)*U(2) - U(1) - PAR(2)*B*U(2)**2)/(1.0D0 + PAR(2)*A)
      END FUNCTION ACCEL

      SUBROUTINE FUNC(NDIM,U,ICP,PAR,IJAC,F,DFDU,DFDP)
      IMPLICIT NONE
      INTEGER, INTENT(IN) :: NDIM, ICP(*), IJAC
      DOUBLE PRECISION, INTENT(IN) :: U(NDIM), PAR(*)
      DOUBLE PRECISION, INTENT(OUT) :: F(NDIM)
      DOUBLE PRECISION, INTENT(INOUT) :: DFDU(NDIM,NDIM), DFDP(NDIM,*)
      DOUBLE PRECISION OM, MU, XI, FE, A, B, DA, DB, M, R
      OM = PAR(1)
      MU = PAR(2)
      XI = PAR(3)
      FE = PAR(4)
      CALL COEFFS(U(1), PAR(5), PAR(6), A, B, DA, DB)
      M = 1.0D0 + MU*A
      R = U(3)**2 + U(4)**2
      F(1) = U(2)
      F(2) = (FE*U(4) - 2.0D0*XI*U(2) - U(1) - MU*B*U(2)**2)/M
      F(3) = U(3) + OM*U(4) - U(3)*R
      F(4) = -OM*U(3) + U(4) - U(4)*R
      IF (IJAC == 0) RETURN
      DFDU(1,1) = 0.0D0
      DFDU(1,2) = 1.0D0
      DFDU(1,3) = 0.0D0
      DFDU(1,4) = 0.0D0
      DFDU(2,1) = (-1.0D0 - MU*DB*U(2)**2 - F(2)*MU*DA)/M
      DFDU(2,2) = (-2.0D0*XI - 2.0D0*MU*B*U(2))/M
      DFDU(2,3) = 0.0D0
      DFDU(2,4) = FE/M
      DFDU(3,1) = 0.0D0
      DFDU(3,2) = 0.0D0
      DFDU(3,3) = 1.0D0 - R - 2.0D0*U(3)**2
      DFDU(3,4) = OM - 2.0D0*U(3)*U(4)
      DFDU(4,1) = 0.0D0
      DFDU(4,2) = 0.0D0
      DFDU(4,3) = -OM - 2.0D0*U(3)*U(4)
      DFDU(4,4) = 1.0D0 - R - 2.0D0*U(4)**2
      IF (IJAC == 1) RETURN
      ! derivatives in PAR(1) = Omega only (the one physical parameter continued)
      DFDP(1,1) = 0.0D0
      DFDP(2,1) = 0.0D0
      DFDP(3,1) = U(4)
      DFDP(4,1) = -U(3)
      END SUBROUTINE FUNC

      SUBROUTINE STPNT(NDIM,U,PAR,T)
      ! The linear response at the starting frequency (A frozen at y = 0): AUTO's Newton corrects it.
      IMPLICIT NONE
      INTEGER, INTENT(IN) :: NDIM
      DOUBLE PRECISION, INTENT(INOUT) :: U(NDIM), PAR(*)
      DOUBLE PRECISION, INTENT(IN) :: T
      DOUBLE PRECISION, PARAMETER :: TPI = 6.283185307179586D0
      DOUBLE PRECISION OM, A, B, DA, DB, TH
      DOUBLE COMPLEX Z, AMP
      CHARACTER(LEN=64) :: BUF
      INTEGER ST
      CALL GET_ENVIRONMENT_VARIABLE('ISOLATOR_OMEGA0', BUF, STATUS=ST)
      OM = 0.1D0
      IF (ST == 0) READ(BUF,*) OM
      PAR(1) = OM
      PAR(2) = 0.5D0
      PAR(3) = 0.02D0
      PAR(4) = 0.05D0
      PAR(5) = 10.0D0
      PAR(6) = 10.0D0
      PAR(11) = TPI/OM
      CALL COEFFS(0.0D0, PAR(5), PAR(6), A, B, DA, DB)
      AMP = PAR(4)/DCMPLX(1.0D0 - (1.0D0 + PAR(2)*A)*OM**2, 2.0D0*PAR(3)*OM)
      TH = TPI*T
      Z = AMP*DCMPLX(COS(TH), SIN(TH))
      U(1) = DBLE(Z)
      U(2) = DBLE(DCMPLX(0.0D0, OM)*Z)
      U(3) = SIN(TH)
      U(4) = COS(TH)
      PAR(12) = ABS(AMP)
      PAR(13) = 0.0D0
      END SUBROUTINE STPNT

      SUBROUTINE PVLS(NDIM,U,PAR)
      ! Walks the whole collocation solution (U is AUTO's UPS(NDIM, 0:NTST*NCOL), the
      ! NCOL+1 equidistant representation points of each mesh interval, as GETP uses it),
      ! evaluating each interval's Lagrange polynomial at NSUB points: PAR(12) = max |y|,
      ! PAR(13) = peak TR; the intervals around each coarse maximum are then sampled at NFINE.
      IMPLICIT NONE
      INTEGER, INTENT(IN) :: NDIM
      DOUBLE PRECISION, INTENT(IN) :: U(NDIM,0:*)
      DOUBLE PRECISION, INTENT(INOUT) :: PAR(*)
      INTEGER, PARAMETER :: NSUB = 16, NFINE = 1024
      INTEGER, SAVE :: NTST = -1, NCOL = -1
      CHARACTER(LEN=64) :: BUF
      INTEGER J, K, ST, JBEST, JY
      DOUBLE PRECISION YMAX, TRMAX, TR, S, V(4)
      IF (NTST < 0) THEN
         CALL GET_ENVIRONMENT_VARIABLE('ISOLATOR_NTST', BUF, STATUS=ST)
         IF (ST /= 0) STOP 'ISOLATOR_NTST is not set'
         READ(BUF,*) NTST
         CALL GET_ENVIRONMENT_VARIABLE('ISOLATOR_NCOL', BUF, STATUS=ST)
         IF (ST /= 0) STOP 'ISOLATOR_NCOL is not set'
         READ(BUF,*) NCOL
      ENDIF
      YMAX = 0.0D0
      TRMAX = 0.0D0
      JBEST = 0
      JY = 0
      DO J = 0, NTST - 1
         DO K = 0, NSUB - 1
            S = DBLE(K)/DBLE(NSUB)
            CALL INTERP(J, S, V)
            IF (ABS(V(1)) > YMAX) THEN
               YMAX = ABS(V(1))
               JY = J
            ENDIF
            TR = ABS(PAR(4)*V(4) - ACCEL4(V))/PAR(4)
            IF (TR > TRMAX) THEN
               TRMAX = TR
               JBEST = J
            ENDIF
         ENDDO
      ENDDO
      ! finer look at the intervals around the coarse peaks of TR and |y|
      DO J = JBEST - 1, JBEST + 1
         DO K = 0, NFINE - 1
            S = DBLE(K)/DBLE(NFINE)
            CALL INTERP(MODULO(J, NTST), S, V)
            TR = ABS(PAR(4)*V(4) - ACCEL4(V))/PAR(4)
            TRMAX = MAX(TRMAX, TR)
         ENDDO
      ENDDO
      DO J = JY - 1, JY + 1
         DO K = 0, NFINE - 1
            S = DBLE(K)/DBLE(NFINE)
            CALL INTERP(MODULO(J, NTST), S, V)
            YMAX = MAX(YMAX, ABS(V(1)))
         ENDDO
      ENDDO
      PAR(12) = YMAX
      PAR(13) = TRMAX
      CONTAINS
         DOUBLE PRECISION FUNCTION ACCEL4(W)
         DOUBLE PRECISION, INTENT(IN) :: W(4)
         DOUBLE PRECISION, EXTERNAL :: ACCEL
         ACCEL4 = ACCEL(W, PAR)
         END FUNCTION ACCEL4
         SUBROUTINE INTERP(JJ, SS, W)
         ! Lagrange polynomial through the NCOL+1 equidistant points of interval JJ at SS in [0,1)
         INTEGER, INTENT(IN) :: JJ
         DOUBLE PRECISION, INTENT(IN) :: SS
         DOUBLE PRECISION, INTENT(OUT) :: W(4)
         INTEGER I, M
         DOUBLE PRECISION C
         W = 0.0D0
         DO I = 0, NCOL
            C = 1.0D0
            DO M = 0, NCOL
               IF (M /= I) C = C*(SS*NCOL - M)/DBLE(I - M)
            ENDDO
            W = W + C*U(1:4, JJ*NCOL + I)
         ENDDO
         END SUBROUTINE INTERP
      END SUBROUTINE PVLS

      SUBROUTINE BCND
      END SUBROUTINE BCND

      SUBROUTINE ICND
      END SUBROUTINE ICND

      SUBROUTINE FOPT
      END SUBROUTINE FOPT
